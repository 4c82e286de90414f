"""Gymnasium environments of uncertnav_env and their registration.

The paper's settings (the world's start and its named goals, observations in metres, dense reward):

==================================  =====================  ====================  ====================
id                                  world                  ``max_episode_steps``  purpose
==================================  =====================  ====================  ====================
``UncertNav-v0``                    ``university_floor``   1000 (100 s)          the paper's floor
``UncertNavFloor3-v0``              ``office_floor3``      1000 (100 s)          validation floor
``UncertNavTeaching-v0``            ``teaching_room``      300 (30 s)            small, for teaching
``UncertNavProcedural-v0``          generated per reset    1000 (100 s)          training diversity
==================================  =====================  ====================  ====================

Task presets for reinforcement learning (``task="random"``: start and goal drawn over the reachable free
space at a start-goal distance in ``goal_distance``; ``observation="unit"``: every channel scaled to [0, 1];
``progress="geodesic"``: the dense reward measures progress along the shortest free path, not the straight
line into a glass wall; ``collision_penalty=1``: a collision still ends the episode, and so forgoes the +10 of
the goal, but PPO trained with the -10 of the paper's ids learned to stand still: on the room preset, 400k
steps gave 16% success with -10 and 62% with -1, ``benchmarks/results/rl/reward_presets.json``):

==================================  =====================  ==========  ==========  ====================
id                                  world                  distance    steps       notes
==================================  =====================  ==========  ==========  ====================
``UncertNavRoomTask-v0``            ``teaching_room``      1-4 m       200         room level
``UncertNavFloorTask-v0``           ``university_floor``   2-20 m      800         floor level
``UncertNavFloorGuidedTask-v0``     ``university_floor``   2-20 m      800         floor level, waypoint
``UncertNavProceduralRoomTask-v0``  100 generated floors   1-4 m       200         room level
``UncertNavProceduralTask-v0``      100 generated floors   2-20 m      800         floor level, curriculum
==================================  =====================  ==========  ==========  ====================

Every preset keyword can be overridden (``gymnasium.make("UncertNavRoomTask-v0", reward="sparse")``; the
held-out evaluation of a policy trained on procedural floors is ``world="university_floor"``). All presets
observe goal distances up to 32 m (``max_goal_distance``), so one policy reads every world alike. The guided
floor preset adds the ``waypoint`` channel: the point 0.5 m ahead on the shortest path to the goal planned
on the floor as the lidar sees it (a perfect laser-built map, without glass and table tops: the paper's
premise), the global plan of a navigation stack, with the policy as its local planner. Without it, PPO on
the floor preset stayed below the go-to-goal heuristic (``benchmarks/results/rl/floor_20min``). The
procedural presets draw a floor per reset from 100 generated once (``procedural_floors``, ``floor_seed`` 0; the
training data of the networks came from other generator seeds).

Every id also has a native vector env (:mod:`.vector`):
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``; ``"sync"`` and ``"async"``
give gymnasium's vectorisers over single envs.

Entry points are ``"module:Class"`` strings, so ``gymnasium.make("uncertnav_env:UncertNav-v0")`` works in a
fresh process (e.g. the workers of an async vector env) and nothing heavy is imported at registration.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENTRY_POINT = "uncertnav_env.envs.uncertnav:UncertNavEnv"
VECTOR_ENTRY_POINT = "uncertnav_env.envs.vector:make_vector_env"
_TASK = {
    "task": "random",
    "observation": "unit",
    "max_goal_distance": 32.0,
    "progress": "geodesic",
    "collision_penalty": 1.0,
}
ENV_IDS: dict[str, dict] = {
    "UncertNav-v0": {"world": "university_floor", "max_episode_steps": 1000},
    "UncertNavFloor3-v0": {"world": "office_floor3", "max_episode_steps": 1000},
    "UncertNavTeaching-v0": {"world": "teaching_room", "max_episode_steps": 300},
    "UncertNavProcedural-v0": {"world": "procedural", "max_episode_steps": 1000},
    "UncertNavRoomTask-v0": {
        "world": "teaching_room",
        "max_episode_steps": 200,
        "kwargs": {**_TASK, "goal_distance": (1.0, 4.0)},
    },
    "UncertNavFloorTask-v0": {
        "world": "university_floor",
        "max_episode_steps": 800,
        "kwargs": {**_TASK, "goal_distance": (2.0, 20.0)},
    },
    "UncertNavFloorGuidedTask-v0": {
        "world": "university_floor",
        "max_episode_steps": 800,
        "kwargs": {**_TASK, "goal_distance": (2.0, 20.0), "waypoint": 0.5},
    },
    "UncertNavProceduralRoomTask-v0": {
        "world": "procedural",
        "max_episode_steps": 200,
        "kwargs": {**_TASK, "goal_distance": (1.0, 4.0), "procedural_floors": 100},
    },
    "UncertNavProceduralTask-v0": {
        "world": "procedural",
        "max_episode_steps": 800,
        "kwargs": {**_TASK, "goal_distance": (2.0, 20.0), "curriculum": True, "procedural_floors": 100},
    },
}
"""Registered ids: the ``world`` argument, the time limit and the other keyword arguments of each."""


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` with Gymnasium (idempotent: ids already registered are kept)."""
    for env_id, spec in ENV_IDS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=ENTRY_POINT,
                vector_entry_point=VECTOR_ENTRY_POINT,
                max_episode_steps=spec["max_episode_steps"],
                kwargs={"world": spec["world"], **spec.get("kwargs", {})},
            )


def __getattr__(name: str):
    if name == "demo":  # imported on first use: registration stays light
        from uncertnav_env.envs.rollout import demo

        return demo
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_IDS", "demo", "register_envs"]
