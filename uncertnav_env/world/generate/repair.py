"""Repairing a generated floor: furniture that cuts a door, corridor or room off (an anchor the robot's disc cannot
reach from the start, on the reachability raster) is resampled, and after a few rounds dropped (:func:`connect`)."""

from __future__ import annotations

import numpy as np
import scipy.ndimage

from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.generate.config import OfficeGenConfig
from uncertnav_env.world.generate.furniture import Furnisher
from uncertnav_env.world.generate.plan import Plan, rounded
from uncertnav_env.world.model import World
from uncertnav_env.world.reachability import Reachability, reachability

_REPAIR_ROUNDS = 6
"""Times a piece that cuts the floor apart is resampled before pieces are only dropped."""


def _blocker(plan: Plan, cfg: OfficeGenConfig, reach: Reachability, cut: list[tuple[float, float]]) -> int:
    """Index of a piece that borders both the reached region and a cut-off anchor's region (else the
    piece nearest to the first cut-off anchor)."""
    labels, _ = scipy.ndimage.label(reach.free)
    rows, cols = reach.cell(np.asarray(cut)).T
    cut_labels = np.unique(labels[rows, cols])
    grow = cfg.robot_radius + plan.grow + 3 * cfg.resolution
    for i, p in enumerate(plan.pieces):
        (r0, c0), (r1, c1) = reach.cell(
            np.array([[p.box[0] - grow, p.box[1] - grow], [p.box[2] + grow, p.box[3] + grow]])
        )
        window = (slice(max(r0, 0), r1 + 1), slice(max(c0, 0), c1 + 1))
        if reach.reached[window].any() and np.isin(labels[window], cut_labels[cut_labels > 0]).any():
            return i
    centres = np.array([[(p.box[0] + p.box[2]) / 2, (p.box[1] + p.box[3]) / 2] for p in plan.pieces])
    return int(np.argmin(np.hypot(*(centres - np.asarray(cut[0])).T)))


def connect(
    plan: Plan, furnisher: Furnisher, name: str, rounds: int = _REPAIR_ROUNDS
) -> tuple[World, Reachability]:
    """Build the world; while furniture cuts a door, corridor or room off (an anchor unreachable), resample
    the piece that blocks (after ``rounds`` resamples, drop it), for the robot's radius grown by ``plan.grow``.
    Returns the world (with the start as provisional goal) and its reachability."""
    cfg = furnisher.cfg
    start_goal = [{"name": "start", "xy": [rounded(plan.start[0]), rounded(plan.start[1])]}]
    for attempt in range(rounds + len(plan.pieces) + 1):
        world = world_from_dict(plan.mapping(name, start_goal), source="<generate_office>")
        reach = reachability(world, cfg.robot_radius + plan.grow, cfg.resolution)
        rows, cols = reach.cell(np.asarray(plan.anchors)).T
        cut = [a for a, ok in zip(plan.anchors, reach.reached[rows, cols], strict=True) if not ok]
        if not cut:
            return world, reach
        if not plan.pieces:
            raise RuntimeError(f"generate_office: structure leaves {cut[0]} unreachable (a generator bug)")
        removed = plan.pieces.pop(_blocker(plan, cfg, reach, cut))
        replacement = furnisher.place(removed.kind) if attempt < rounds else None
        if replacement is not None:
            plan.pieces.append(replacement)
    raise AssertionError("unreachable")
