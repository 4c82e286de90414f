"""SB3ProcessVecEnv: robots split over worker processes step exactly like one native vector env of them all,
through resets, seeds and attribute calls; a failing worker raises its error instead of hanging. (Training
with the default start method, forkserver, is tested through ``uncertnav-rl``: tests/test_rl.py.)"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uncertnav_env.envs.sb3 import SB3ProcessVecEnv, sb3_vec_env  # noqa: E402

ENV_ID = "UncertNavRoomTask-v0"


@pytest.mark.timeout(120)
def test_process_vec_env_equals_one_native_vector_env():
    one = sb3_vec_env(ENV_ID, 5, max_episode_steps=30)
    split = sb3_vec_env(ENV_ID, 5, processes=2, start_method="fork", max_episode_steps=30)
    try:
        assert isinstance(split, SB3ProcessVecEnv) and split.shares == [[0, 1, 2], [3, 4]]
        assert split.observation_space == one.observation_space
        one.seed(7)
        split.seed(7)
        a, b = one.reset(), split.reset()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
        rng = np.random.default_rng(0)
        ends = 0
        for _ in range(70):  # time-outs at 30 steps and collisions: autoresets on both sides
            actions = rng.uniform(-1, 1, (5, 2)).astype(np.float32)
            (oa, ra, da, ia), (ob, rb, db, ib) = one.step(actions), split.step(actions)
            np.testing.assert_array_equal(oa["laser"], ob["laser"])
            np.testing.assert_array_equal(ra, rb)
            np.testing.assert_array_equal(da, db)
            for x, y in zip(ia, ib, strict=True):
                assert x.keys() == y.keys() and x["collision_material"] == y["collision_material"]
                if "terminal_observation" in x:
                    np.testing.assert_array_equal(
                        x["terminal_observation"]["goal"], y["terminal_observation"]["goal"]
                    )
            ends += int(da.sum())
        assert ends >= 5
        assert split.get_attr("goal_tolerance", [1, 4]) == [0.3, 0.3]
        split.set_attr("goal_tolerance", 0.5, indices=[4])
        assert split.get_attr("goal_tolerance") == [0.3, 0.3, 0.3, 0.3, 0.5]
        assert len(split.env_method("render_frame", indices=[0, 3])) == 2
    finally:
        one.close()
        split.close()


@pytest.mark.timeout(120)
def test_failing_worker_raises_its_error():
    with pytest.raises(RuntimeError, match="worker 0 .* failed:(.|\n)*max_episode_steps"):
        sb3_vec_env(ENV_ID, 2, processes=2, start_method="fork", max_episode_steps=-3)
    with pytest.raises(ValueError, match="processes must be an integer"):
        sb3_vec_env(ENV_ID, 2, processes=3)
