"""The aggregate of several runs (uncertnav_env.stats): the interquartile mean against hand-computed values and
scipy's trim_mean, and the stratified bootstrap interval against cases worked out by hand and against rliable
(where it is installed)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.stats

from uncertnav_env.stats import iqm, stratified_bootstrap_ci


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ([3.0], 3.0),  # fewer than 4 values: nothing trimmed, the mean
        ([1.0, 2.0, 9.0], 4.0),
        ([1.0, 2.0, 3.0, 4.0], 2.5),  # one trimmed at each end: (2 + 3) / 2
        ([100.0, 2.0, 3.0, 4.0, 1.0], 3.0),  # 5 runs: floor(5/4) = 1 at each end, the mean of 2, 3, 4
        ([0.0, 0.0, 0.1, 0.2, 0.2, 0.9, 1.0], (0.0 + 0.1 + 0.2 + 0.2 + 0.9) / 5),
        (list(range(8)), 3.5),  # two at each end: (2 + 3 + 4 + 5) / 4
        ([[0.1, 0.5], [0.7, 0.3]], 0.4),  # a (runs, tasks) matrix is one pool: 0.3 and 0.5 remain
    ],
)
def test_iqm_by_hand(values, expected):
    assert iqm(values) == pytest.approx(expected, abs=1e-12)


def test_iqm_is_scipys_trim_mean():
    rng = np.random.default_rng(3)
    for n in range(1, 23):
        x = rng.normal(size=(n, 3))
        assert iqm(x) == pytest.approx(scipy.stats.trim_mean(x, 0.25, axis=None), rel=1e-12)
        np.testing.assert_allclose(iqm(x, axis=0), scipy.stats.trim_mean(x, 0.25, axis=0), rtol=1e-12)
    with pytest.raises(ValueError, match="no values"):
        iqm([])


def test_bootstrap_resamples_runs_within_each_task():
    """Columns that do not vary between runs give the same statistic in every resample (runs are never drawn from
    another task's column); so does one run."""
    constant_columns = [[0.2, 0.9], [0.2, 0.9], [0.2, 0.9]]
    assert stratified_bootstrap_ci(constant_columns, np.mean, reps=500) == pytest.approx((0.55, 0.55))
    assert stratified_bootstrap_ci([[0.3, 0.6, 0.9]], iqm, reps=100) == pytest.approx((0.6, 0.6))


def test_bootstrap_percentiles_by_hand():
    """Two runs of one task, scored 0 and 1: a resample's mean is 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4,
    so the 2.5th and 97.5th percentiles are 0 and 1, and the 30th and 70th (a 40% interval) both 0.5. Four runs:
    the 256 equally likely resamples enumerate to the exact quantiles (the 7th and the 250th smallest mean; the
    Monte-Carlo quantiles fall on them, far from the jumps of the distribution)."""
    assert stratified_bootstrap_ci([0.0, 1.0], np.mean, reps=4000, seed=1) == (0.0, 1.0)
    assert stratified_bootstrap_ci([0.0, 1.0], np.mean, reps=4000, confidence=0.4, seed=1) == (0.5, 0.5)
    runs = [0.0, 0.2, 0.5, 1.0]
    means = np.sort([np.mean(c) for c in itertools.product(runs, repeat=4)])
    exact = (means[int(np.ceil(0.025 * 256)) - 1], means[int(np.ceil(0.975 * 256)) - 1])
    assert stratified_bootstrap_ci(runs, np.mean, reps=100_000, seed=2) == pytest.approx(exact, abs=1e-9)


def test_bootstrap_is_seeded_and_checks_its_input():
    scores = np.random.default_rng(0).uniform(size=(5, 2))
    assert stratified_bootstrap_ci(scores, reps=2000, seed=4) == stratified_bootstrap_ci(
        scores, reps=2000, seed=4
    )
    low, high = stratified_bootstrap_ci(scores, reps=2000)
    assert low <= iqm(scores) <= high
    with pytest.raises(ValueError, match="finite"):
        stratified_bootstrap_ci([0.1, np.nan])
    with pytest.raises(ValueError, match="non-empty"):
        stratified_bootstrap_ci(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="reps"):
        stratified_bootstrap_ci([0.1, 0.2], reps=0)


def test_against_rliable():
    """rliable's point estimate equals ours exactly, and its interval (its own random stream) agrees within the
    Monte-Carlo error of 4,000 resamples each."""
    rliable = pytest.importorskip("rliable.library")
    from rliable import metrics

    scores = np.random.default_rng(7).uniform(size=(5, 3)) + [0.0, 1.0, 3.0]  # tasks far apart: strata matter
    saved = np.random.get_state()  # noqa: NPY002 (rliable draws from the global generator: seeded, restored)
    np.random.seed(0)  # noqa: NPY002
    try:
        point, interval = rliable.get_interval_estimates(
            {"a": scores}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=4_000
        )
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    assert point["a"][0] == pytest.approx(iqm(scores), rel=1e-12)
    low, high = stratified_bootstrap_ci(scores, reps=4_000)
    assert (low, high) == pytest.approx((interval["a"][0, 0], interval["a"][1, 0]), abs=0.03)
