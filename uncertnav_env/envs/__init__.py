"""Gymnasium environments of uncertnav_env and their registration.

================================  =====================  ====================  ===================
id                                world                  ``max_episode_steps``  purpose
================================  =====================  ====================  ===================
``UncertNav-v0``                  ``university_floor``   1000 (100 s)          the paper's floor
``UncertNavFloor3-v0``            ``office_floor3``      1000 (100 s)          validation floor
``UncertNavTeaching-v0``          ``teaching_room``      300 (30 s)            small, for teaching
``UncertNavProcedural-v0``        generated per reset    1000 (100 s)          training diversity
================================  =====================  ====================  ===================

Entry points are ``"module:Class"`` strings, so ``gymnasium.make("uncertnav_env:UncertNav-v0")`` works in a
fresh process (e.g. the workers of an async vector env) and nothing heavy is imported at registration.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENTRY_POINT = "uncertnav_env.envs.uncertnav:UncertNavEnv"
ENV_IDS: dict[str, dict] = {
    "UncertNav-v0": {"world": "university_floor", "max_episode_steps": 1000},
    "UncertNavFloor3-v0": {"world": "office_floor3", "max_episode_steps": 1000},
    "UncertNavTeaching-v0": {"world": "teaching_room", "max_episode_steps": 300},
    "UncertNavProcedural-v0": {"world": "procedural", "max_episode_steps": 1000},
}
"""Registered ids: the ``world`` argument and the time limit of each."""


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` with Gymnasium (idempotent: ids already registered are kept)."""
    for env_id, spec in ENV_IDS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=ENTRY_POINT,
                max_episode_steps=spec["max_episode_steps"],
                kwargs={"world": spec["world"]},
            )


def __getattr__(name: str):
    if name == "demo":  # imported on first use: registration stays light
        from uncertnav_env.envs.rollout import demo

        return demo
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_IDS", "demo", "register_envs"]
