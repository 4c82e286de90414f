"""uncertnav_env: indoor navigation with a single-height 2D lidar that cannot see glass and tables.

Implements "Deep Network Uncertainty Maps for Indoor Navigation" (Verdoja, Lundell, Kyrki). Importing the
package registers the Gymnasium environment ids (see :mod:`uncertnav_env.envs`).
"""

__version__ = "0.1.0"

from uncertnav_env.envs import register_envs as _register_envs

_register_envs()
