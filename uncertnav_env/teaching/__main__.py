"""``python -m uncertnav_env.teaching``: the same as ``uncertnav-teach``."""

import sys

from uncertnav_env.teaching.app import main

sys.exit(main())
