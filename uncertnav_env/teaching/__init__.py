"""Teaching mode: an interactive window (``uncertnav-teach``), a scripted lesson, and the session behind both.

* :class:`~uncertnav_env.teaching.session.TeachSession`: the robot, its own maps and plans, and the picture;
* :mod:`~uncertnav_env.teaching.lesson`: the scripted lesson ``glass`` in ``teaching_room``;
* :mod:`~uncertnav_env.teaching.app`: the pygame window (its command line is :mod:`uncertnav_env.cli.teach`);
* :mod:`~uncertnav_env.teaching.keys`: every key binding, in one table.
"""

from uncertnav_env.teaching.keys import KEYS, MOUSE, help_text
from uncertnav_env.teaching.session import TeachConfig, TeachSession

__all__ = ["KEYS", "MOUSE", "TeachConfig", "TeachSession", "help_text"]
