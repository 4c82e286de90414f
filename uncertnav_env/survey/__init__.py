"""The survey of a world: the mapping run through it and the maps built from its scans (the collision
benchmark's first two stages, paper section IV-C), and those maps cached on disk as the env's prior maps.

* :mod:`.mapping_run`: :func:`~.mapping_run.survey_world` drives the goal tour and the planned viewpoints
  (:mod:`.viewpoints`) in Pymunk, recording every scan, then builds the SLAM map and the uncertainty maps of
  Algorithm 1 (:mod:`.methods`: one :class:`~.methods.MapMethod` per map) and their layered costmaps.
* :mod:`.prior`: one world's map of one method, built once and kept in a per-user cache folder (the env's
  ``waypoint_map`` plans on it).
* :mod:`.online`: one robot's maps built scan by scan during an episode, and their costmap (the env's
  ``waypoint_map="online:<estimator>"``).

Above ``physics`` (the mapping run drives the robot), below ``envs`` and ``collision``, which both use it.
"""
