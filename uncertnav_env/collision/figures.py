"""Figures of the collision benchmark, as in the paper: Fig. 6 (the maps, invisible obstacles and goals) and
Fig. 7 (sample paths on each map, invisible obstacles green when avoided, red when hit). Return PNG bytes."""

from __future__ import annotations

import io
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from scipy import ndimage  # noqa: E402

from uncertnav_env.collision.config import MapMethod  # noqa: E402
from uncertnav_env.collision.scenario import Scenario  # noqa: E402
from uncertnav_env.collision.trips import TripResult, densify  # noqa: E402
from uncertnav_env.mapping.rosmap import FREE_THRESH, OCCUPIED_THRESH  # noqa: E402

_RED = np.array([0.85, 0.05, 0.05])
_GREEN = np.array([0.15, 0.75, 0.35])
_BLUE = "#1f5fd6"


def _slam_gray(scenario: Scenario) -> np.ndarray:
    """RGB of the SLAM map: occupied black, free white, unknown grey (from its occupancy probability)."""
    occ = scenario.maps["slam"].occupancy()
    g = np.where(occ > OCCUPIED_THRESH, 0.0, np.where(occ < FREE_THRESH, 1.0, 0.75))
    return np.repeat(g[..., None], 3, axis=2)


def _overlay(rgb: np.ndarray, mask_or_alpha: np.ndarray, colour: np.ndarray) -> np.ndarray:
    a = mask_or_alpha.astype(np.float64)[..., None]
    return rgb * (1 - a) + colour * a


def _uncertainty_rgb(scenario: Scenario, key: str) -> np.ndarray:
    """SLAM map in grey with the uncertainty map's occupancy above 0.5 in degrees of red (paper Fig. 6)."""
    occ = scenario.maps[key].occupancy()
    alpha = np.clip((occ - 0.5) * 2.0, 0.0, 1.0) ** 0.6 * 0.95
    return _overlay(_slam_gray(scenario), alpha, _RED * 0.9)


def _show(ax, rgb: np.ndarray, scenario: Scenario, title: str) -> None:
    ax.imshow(rgb, origin="lower", extent=scenario.grid.extent, interpolation="nearest")
    ax.set_title(title, fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _grid_axes(n: int, scenario: Scenario):
    cols = 3 if n > 4 else 2
    rows = int(np.ceil(n / cols))
    x0, y0, x1, y1 = scenario.grid.bounds
    w = 6.0
    h = w * (y1 - y0) / (x1 - x0) + 0.5
    fig, axes = plt.subplots(rows, cols, figsize=(w * cols, h * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    return fig, list(axes.flat[:n])


def maps_figure(scenario: Scenario, methods: Sequence[MapMethod]) -> bytes:
    """Fig. 6: (a) the SLAM map with the invisible obstacles (red), the goals (blue) and the mapping path; then
    each uncertainty map in red over the SLAM map."""
    others = [m for m in methods if m.estimator is not None]
    fig, axes = _grid_axes(1 + len(others), scenario)
    rgb = _overlay(_slam_gray(scenario), scenario.invisible, _RED)
    _show(axes[0], rgb, scenario, f"(a) SLAM map, {scenario.name}")
    if scenario.mapping_poses is not None:
        axes[0].plot(*scenario.mapping_poses[:, :2].T, color=_BLUE, lw=0.6, alpha=0.6, label="mapping run")
    axes[0].scatter(*scenario.goals.T, s=28, c=_BLUE, marker="o", edgecolors="white", zorder=3, label="goals")
    for name, xy in zip(scenario.goal_names, scenario.goals, strict=True):
        axes[0].annotate(name, xy, fontsize=5, color=_BLUE, xytext=(3, 3), textcoords="offset points")
    handles = [Patch(color=_RED, label="invisible obstacles (ground truth)")]
    axes[0].legend(handles=handles + axes[0].get_legend_handles_labels()[0], fontsize=6, loc="lower right")
    for i, (ax, m) in enumerate(zip(axes[1:], others, strict=True)):
        _show(
            ax,
            _uncertainty_rgb(scenario, m.key),
            scenario,
            f"({chr(98 + i)}) {m.map_label} ({m.model_label})",
        )
    fig.suptitle(
        "Maps built from the mapping run (uncertainty maps: occupancy > 0.5 in degrees of red)", fontsize=11
    )
    return _png(fig)


def sample_pairs(trips: dict[str, list[TripResult]], k: int = 3) -> list[tuple[int, int]]:
    """``k`` trips to draw: the first distinct ones whose SLAM plan hits an invisible obstacle, then the first
    distinct trips of the sequence (an illustration choice, stated in the figure title)."""
    results = trips.get("slam") or next(iter(trips.values()))
    seen: list[tuple[int, int]] = []
    for want_hit in (True, False):
        for r in results:
            pair = (r.start, r.goal)
            if pair not in seen and (r.invisible_hit or not want_hit) and len(seen) < k:
                seen.append(pair)
    return seen


def paths_figure(
    scenario: Scenario,
    methods: Sequence[MapMethod],
    plans: dict[str, dict[tuple[int, int], np.ndarray]],
    trips: dict[str, list[TripResult]],
) -> bytes:
    """Fig. 7: the same sample trips planned on every map (blue), invisible obstacles green / red if hit."""
    pairs = sample_pairs(trips)
    fig, axes = _grid_axes(len(methods), scenario)
    grid = scenario.grid
    labels, n_obstacles = ndimage.label(scenario.invisible, structure=np.ones((3, 3)))
    for ax, m in zip(axes, methods, strict=True):
        occ = scenario.maps[m.key].occupancy()
        base = np.repeat((1.0 - 0.6 * occ)[..., None], 3, axis=2)
        if m.estimator is None:
            base = _slam_gray(scenario)
        drawn = [plans[m.key][p] for p in pairs if p in plans[m.key]]
        hit = np.zeros(n_obstacles + 1, dtype=bool)
        for path in drawn:
            rc = grid.world_to_cell(densify(path, grid.resolution / 2))
            rc = rc[grid.contains(rc)]
            hit[labels[rc[:, 0], rc[:, 1]]] = True
        hit[0] = False
        rgb = _overlay(base, scenario.invisible & ~hit[labels], _GREEN)
        rgb = _overlay(rgb, hit[labels], _RED)
        _show(ax, rgb, scenario, f"{m.map_label} ({m.model_label})")
        for path in drawn:
            ax.plot(*path.T, color=_BLUE, lw=1.2)
            ax.plot(*path[0], "o", color=_BLUE, ms=3)
            ax.plot(*path[-1], "*", color=_BLUE, ms=6)
    names = ", ".join(f"{scenario.goal_names[a]}->{scenario.goal_names[b]}" for a, b in pairs)
    fig.suptitle(
        f"Sample plans ({names}); invisible obstacles in green, red where a drawn plan enters one",
        fontsize=10,
    )
    return _png(fig)
