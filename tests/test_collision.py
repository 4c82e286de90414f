"""The collision benchmark: trip sequences, statistics, scoring, and an end-to-end run on the teaching world whose
table must agree with its CSV/JSON, and whose written ROS maps reproduce the paper's metric in external mode."""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from uncertnav_env import collision as ex
from uncertnav_env.cli.benchmark import main as benchmark_main
from uncertnav_env.mapping.grid import GridSpec


@given(st.integers(2, 20), st.integers(1, 300), st.integers(0, 2**32 - 1))
def test_trip_sequence_never_repeats_a_goal_and_is_seeded(n_goals, trips, seed):
    seq = ex.trip_sequence(n_goals, trips, np.random.default_rng(seed))
    assert seq.shape == (trips + 1,)
    assert np.all((seq >= 0) & (seq < n_goals))
    assert np.all(seq[1:] != seq[:-1])
    assert np.array_equal(seq, ex.trip_sequence(n_goals, trips, np.random.default_rng(seed)))


def test_trip_sequence_visits_every_goal_uniformly():
    seq = ex.trip_sequence(15, 15000, np.random.default_rng(1))
    counts = np.bincount(seq, minlength=15)
    assert counts.min() > 0.85 * 1000 and counts.max() < 1.15 * 1000


def test_trip_sequence_needs_two_goals():
    with pytest.raises(ValueError, match="at least 2 goals"):
        ex.trip_sequence(1, 10, np.random.default_rng(0))


# Reference outputs of glibc 2.36 rand(), recorded with this C program (``./rand SEED N``):
#     #include <stdio.h>
#     #include <stdlib.h>
#     int main(int c, char **v) { srand(strtoul(v[1], 0, 10)); for (int i = 0; i < atoi(v[2]); i++)
#                                 printf("%d\n", rand()); }
GLIBC_RAND = {
    1: [1804289383, 846930886, 1681692777, 1714636915, 1957747793],
    42: [71876166, 708592740, 1483128881],
    2**31 + 5: [902410239, 292943431, 1491539546],
    2**32 - 1: [254925627, 1205188300, 366127624],
}
GLIBC_C_SOURCE = r"""
#include <gnu/libc-version.h>
#include <stdio.h>
#include <stdlib.h>
int main(int argc, char **argv) {
    unsigned seed = strtoul(argv[1], 0, 10);
    int n = atoi(argv[2]), goals = atoi(argv[3]), current = 0;
    srand(seed);
    for (int i = 0; i < n; i++) printf("%d\n", rand());
    srand(seed);  /* the authors' randomPointSeq: from goal 0, never the current goal */
    printf("%d\n", current);
    for (int i = 0; i < n; i++) {
        int p = rand() % (goals - 1);
        if (p >= current) p++;
        printf("%d\n", current = p);
    }
    return gnu_get_libc_version() == 0;
}
"""


def test_glibc_rand_matches_recorded_glibc_output():
    for seed, expected in GLIBC_RAND.items():
        rand = ex.GlibcRand(seed)
        assert [rand() for _ in expected] == expected
    zero, one = ex.GlibcRand(0), ex.GlibcRand(1)  # glibc seeds 1 for srand(0)
    assert [zero() for _ in range(50)] == [one() for _ in range(50)]


@pytest.fixture(scope="module")
def glibc_program(tmp_path_factory):
    """The C program above, compiled against this machine's glibc (skips where there is no gcc or glibc)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc to compile the glibc reference program")
    folder = tmp_path_factory.mktemp("glibc")
    (folder / "rand.c").write_text(GLIBC_C_SOURCE)
    built = subprocess.run(
        [gcc, "-o", str(folder / "rand"), str(folder / "rand.c")], capture_output=True, timeout=60
    )
    if built.returncode != 0:
        pytest.skip(f"cannot build the glibc reference program (not glibc?): {built.stderr.decode()[:200]}")
    return folder / "rand"


@pytest.mark.parametrize("seed", [0, 1, 7, 12345, 2**31 - 1, 2**31, 2**32 - 1])
def test_glibc_rand_and_paper_sequence_match_compiled_glibc(glibc_program, seed):
    n, goals = 2000, 15
    out = subprocess.run([str(glibc_program), str(seed), str(n), str(goals)], capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()  # fmt: skip
    values = [int(v) for v in out]
    rand = ex.GlibcRand(seed)
    assert [rand() for _ in range(n)] == values[:n]
    np.testing.assert_array_equal(ex.paper_trip_sequence(goals, n, seed), values[n:])


@given(st.integers(2, 20), st.integers(1, 300), st.integers(0, 2**32 - 1))
def test_paper_sequence_starts_at_goal_0_and_never_repeats_a_goal(n_goals, trips, seed):
    seq = ex.paper_trip_sequence(n_goals, trips, seed)
    assert seq.shape == (trips + 1,) and seq[0] == 0
    assert np.all((seq >= 0) & (seq < n_goals)) and np.all(seq[1:] != seq[:-1])


def test_paper_sequence_known_start_and_config_choice():
    # srand(0) == srand(1): rand() % 14 = 1, 4, 9, 5, 1 -> goals 0, 2, 5, 10, 5, 1 (+1 where p >= current)
    np.testing.assert_array_equal(ex.paper_trip_sequence(15, 5, 0), [0, 2, 5, 10, 5, 1])
    with pytest.raises(ValueError, match="trip_order"):
        ex.BenchmarkConfig(trip_order="random")
    with pytest.raises(ValueError, match="at least 2 goals"):
        ex.paper_trip_sequence(1, 3)


def test_wilson_interval_known_values():
    lo, hi = ex.wilson_interval(0, 400)
    assert lo == 0.0 and hi == pytest.approx(0.00952, abs=1e-4)
    lo, hi = ex.wilson_interval(23, 400)  # the paper's SLAM row
    assert lo == pytest.approx(0.0386, abs=1e-3) and hi == pytest.approx(0.0848, abs=1e-3)
    assert ex.wilson_interval(0, 0) == (0.0, 1.0)


def test_path_hits_and_densify_catch_a_thin_band():
    grid = GridSpec((0.0, 0.0), 0.05, (40, 40))
    band = np.zeros(grid.shape, dtype=bool)
    band[:, 20] = True  # one cell thick, like a glass pane
    path = np.array([[0.2, 0.3], [1.8, 1.7]])  # its two waypoints lie on either side
    assert not ex.path_hits(path, band, grid)
    dense = ex.densify(path, grid.resolution / 2)
    assert ex.path_hits(dense, band, grid)
    assert np.max(np.hypot(*np.diff(dense, axis=0).T)) <= grid.resolution / 2 + 1e-12
    assert ex.path_length(dense) == pytest.approx(math.dist(*path))


@pytest.fixture(scope="module")
def teaching_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    code = benchmark_main(
        ["--world", "teaching_room", "--trips", "12", "--trip-order", "paper", "--mc-dropout-passes", "8",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    return out


def test_benchmark_end_to_end_table_matches_csv_and_json(teaching_run, capsys):
    rows = json.loads((teaching_run / "results.json").read_text())["rows"]
    with open(teaching_run / "results.csv") as fh:
        csv_rows = list(csv.DictReader(fh))
    lines = (teaching_run / "table.md").read_text().splitlines()
    first = lines[: lines.index("")]  # the results table; the coverage and per-obstacle tables follow
    table = [line for line in first if line.startswith("| ")][1:]  # rows below the header
    assert [r["key"] for r in rows] == [m.key for m in ex.ALL_METHODS]
    meta = json.loads((teaching_run / "results.json").read_text())["meta"]
    assert meta["config"]["mc_dropout_passes"] == 8
    learned = {f"{m.estimator}.pt" for m in ex.ALL_METHODS if m.estimator not in (None, "oracle")}
    assert learned and set(meta["provenance"]["weights"]) == learned  # every weights file the maps used
    assert meta["provenance"]["commit"] and meta["provenance"]["version"]
    assert len(csv_rows) == len(rows) == len(table)
    for r, c, line in zip(rows, csv_rows, table, strict=True):
        cells = [x.strip() for x in line.strip("|").split("|")]
        assert cells[0] == r["map"] and cells[1] == r["model"]
        assert int(cells[2]) == r["collisions"] == int(c["collisions"])
        assert cells[3] == f"{r['collisions_pct']:.2f}%"
        assert r["trips"] == 12
        assert (
            r["collisions"] <= r["disc_collisions"]
        )  # a waypoint in an invisible obstacle: the disc touches it
        assert r["success_pct"] == pytest.approx(100.0 - r["collisions_pct"] - r["no_plan_pct"])
        assert "| no plan |" in lines[0]
        assert 0.0 <= r["spl"] <= 1.0
    for name in ("fig6_maps.png", "fig7_paths.png"):
        assert (teaching_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_oracle_map_avoids_every_invisible_obstacle(teaching_run):
    doc = json.loads((teaching_run / "results.json").read_text())
    rows = {r["key"]: r for r in doc["rows"]}
    assert rows["oracle"]["collisions"] == 0
    assert rows["oracle"]["no_plan"] == 0
    # the mapping run saw the invisible faces: the oracle map is lethal on them, the laser-only map mostly not
    cov = doc["meta"]["coverage"]["seed 0"]
    assert cov["viewpoints"] >= 1 and cov["mapping_scans"] == doc["meta"]["mapping_scans"]
    assert cov["passing_pct"]["invisible"] >= 95.0 and cov["lethal_pct"]["oracle"]["invisible"] >= 95.0
    assert cov["lethal_pct"]["slam"]["invisible"] < 50.0 < cov["lethal_pct"]["slam"]["all"]
    # the per-obstacle breakdown names what the SLAM plans crossed, in results.json and obstacles.csv
    slam_obstacles = {o["obstacle"] for o in doc["obstacles"] if o["slam_trips"] > 0}
    assert bool(slam_obstacles) == (rows["slam"]["collisions"] > 0)
    assert sum(o["oracle_trips"] for o in doc["obstacles"]) == 0
    assert (teaching_run / "obstacles.csv").read_text().startswith("world,run,obstacle,")


def external_args(maps, *more):
    """Command line of the external-maps mode on the maps a simulator run wrote, plus ``more``."""
    files = ["--slam-map", maps / "slam.yaml", "--ground-truth", maps / "ground_truth.yaml", "--goals"]
    return [str(a) for a in [*files, maps / "goals.yaml", *more]]


def test_external_mode_on_written_maps_reproduces_the_paper_metric(teaching_run, tmp_path):
    maps = teaching_run / "maps"
    args = external_args(maps, "--trips", 12, "--trip-order", "paper", "--out", tmp_path)
    keys = [m.key for m in ex.PAPER_METHODS[1:] + ex.EXTRA_METHODS]
    for key in keys:
        args += ["--uncertainty-map", f"{key}={maps / (key + '.yaml')}"]
    assert benchmark_main(args) == 0
    sim = {r["key"]: r for r in json.loads((teaching_run / "results.json").read_text())["rows"]}
    ext = {r["key"]: r for r in json.loads((tmp_path / "results.json").read_text())["rows"]}
    assert set(ext) == {"slam", *keys}
    for key in ext:
        for score in ("collisions", "disc_collisions", "no_plan", "success_pct", "spl"):
            assert ext[key][score] == pytest.approx(sim[key][score]), (key, score)
        assert "driven_collisions" not in ext[key]
    # the comparison must be able to fail: some uncertainty layer, not only the SLAM map, has collisions
    assert sum(ext[key]["collisions"] for key in keys) > 0


def test_external_mode_rejects_maps_on_different_grids(teaching_run, tmp_path):
    from uncertnav_env.mapping.rosmap import RosMap, write_ros_map

    other = RosMap.from_ros_values(np.zeros((5, 5), dtype=np.int8), GridSpec((0.0, 0.0), 0.05, (5, 5)))
    write_ros_map(tmp_path / "small.yaml", other)
    maps = teaching_run / "maps"
    with pytest.raises(ValueError, match="small.yaml: grid"):
        ex.external_scenario(
            maps / "slam.yaml", {"u": tmp_path / "small.yaml"}, maps / "ground_truth.yaml", maps / "goals.yaml",
            ex.BenchmarkConfig(),
        )  # fmt: skip


def _result_paths(run) -> dict:
    return {k: run / f for k, f in [("json", "results.json"), ("csv", "results.csv"), ("table", "table.md"),
            ("fig_maps", "fig6_maps.png"), ("fig_paths", "fig7_paths.png")]}  # fmt: skip


def test_update_results_rewrites_only_the_results_block(teaching_run, tmp_path):
    from uncertnav_env.collision.report import rewrite_results_block

    page = tmp_path / "README.md"
    page.write_text("# title\n\n<!-- results:start -->\nold\n<!-- results:end -->\n\ntail\n")
    local = {}
    for k, p in _result_paths(teaching_run).items():
        local[k] = tmp_path / p.name
        local[k].write_bytes(p.read_bytes())
    rewrite_results_block(page, "| table |\n", local, "uncertnav-benchmark --update-results README.md")
    text = page.read_text()
    assert text.startswith("# title\n") and text.endswith("\n\ntail\n")
    assert "old" not in text and "| table |" in text and "(fig6_maps.png)" in text


def test_update_results_links_results_outside_the_pages_folder(teaching_run, tmp_path, monkeypatch, capsys):
    """docs/results.md with the results in benchmarks/results/collision/: links climb out of docs/."""
    monkeypatch.chdir(tmp_path)
    Path("docs").mkdir()
    page = Path("docs/results.md")
    page.write_text("# results\n\n<!-- results:start -->\nold\n<!-- results:end -->\n")
    Path("benchmarks/results").mkdir(parents=True)
    out = Path("benchmarks/results/collision")
    args = external_args(teaching_run / "maps", "--trips", 3, "--out", out, "--update-results", page)
    assert benchmark_main(args) == 0
    assert "docs/results.md (results block rewritten)" in capsys.readouterr().out
    text = page.read_text()
    assert text.startswith("# results\n\n<!-- results:start -->\n_Generated by `uncertnav-benchmark "
                           "--update-results docs/results.md` on world `")  # fmt: skip
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert links == [f"../benchmarks/results/collision/{f}" for f in
                     ("results.json", "results.csv", "fig6_maps.png", "fig7_paths.png")]  # fmt: skip
    assert all((page.parent / link).is_file() for link in links)


def test_several_seeds_add_pooled_rows(teaching_run, tmp_path):
    maps = teaching_run / "maps"
    args = external_args(maps, "--trips", 7, "--seeds", 3, 4, "--out", tmp_path)
    args += ["--uncertainty-map", f"laplace={maps / 'laplace.yaml'}"]
    assert benchmark_main(args) == 0
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    assert [r["seed"] for r in rows] == [3, 3, 4, 4, "all", "all"]
    for key in ("slam", "laplace"):
        per_seed = [r for r in rows if r["key"] == key and r["seed"] != "all"]
        pooled = next(r for r in rows if r["key"] == key and r["seed"] == "all")
        assert pooled["trips"] == 14
        assert pooled["collisions"] == sum(r["collisions"] for r in per_seed)
    assert "(all seeds)" in (tmp_path / "table.md").read_text()


def test_config_rejects_methods_without_the_slam_map_or_with_duplicate_keys():
    with pytest.raises(ValueError, match="must include 'slam'"):
        ex.BenchmarkConfig(methods=ex.PAPER_METHODS[1:])
    with pytest.raises(ValueError, match="unique keys"):
        ex.BenchmarkConfig(methods=ex.PAPER_METHODS + ex.PAPER_METHODS[-1:])
    from uncertnav_env.survey import methods as survey_methods

    assert ex.BenchmarkConfig().methods == ex.ALL_METHODS
    shipped = [
        m for m in ex.PLUS_METHODS if survey_methods._shipped(m.estimator)
    ]  # the H+ maps whose weights ship
    assert [m.key for m in ex.ALL_METHODS] == [
        m.key for m in ex.PAPER_METHODS + ex.EXTRA_METHODS + tuple(shipped)
    ]
    assert not survey_methods._shipped("no_such_estimator")


# ---------------------------------------------------------------------------------------------------------
# The three scores, success and SPL on hand-made trips where they disagree


@pytest.fixture(scope="module")
def score_room():
    """A 6 x 4 m walled room: a glass pane across x = 3 (y 0..2), an opaque block whose top face lies at
    y = 3.001 (just inside raster row 60, so that row is its last marked row), and a table top."""
    from uncertnav_env.collision.mapping_run import obstacle_labels
    from uncertnav_env.collision.scenario import Scenario, obstacle_costs
    from uncertnav_env.physics import Physics
    from uncertnav_env.planning.costmap import CostmapParams
    from uncertnav_env.robot import RobotConfig
    from uncertnav_env.world.fileformat import world_from_dict
    from uncertnav_env.world.raster import disc_cells, rasterize_solids

    data = {
        "format": "uncertnav-world",
        "version": 1,
        "name": "scores",
        "obstacles": [
            _ROOM_WALL,
            _ROOM_PANE,
            {"kind": "block", "polygon": [[1.5, 2.8], [4.5, 2.8], [4.5, 3.001], [1.5, 3.001]], "height": 1.0},
            {"kind": "table", "center": [4.3, 1.0], "size": [0.8, 0.8]},
        ],
        "start": {"xy": [0.5, 0.5]},
        "goals": [
            {"name": "w", "xy": [0.5, 1.0]},
            {"name": "e", "xy": [5.5, 1.0]},
            {"name": "n", "xy": [5.5, 3.5]},
        ],
    }
    world = world_from_dict(data)
    robot = RobotConfig()
    grid = GridSpec((-0.5, -0.5), 0.05, (100, 140))
    params = CostmapParams()
    obstacle = rasterize_solids(world.collidable_solids(robot.height), grid)
    labels, names = obstacle_labels(world, world.invisible_solids(robot.height, 0.3), grid)
    scenario = Scenario(
        name="scores", grid=grid, goals=world.goal_points, goal_names=["w", "e", "n"], maps={}, costs={},
        invisible=labels > 0, obstacle=obstacle, safe_costs=obstacle_costs(obstacle, grid, params),
        disc=disc_cells(obstacle, grid, robot.radius), invisible_labels=labels, obstacle_names=names,
    )  # fmt: skip
    physics = Physics(world, robot, dt=0.1)
    return ex.trips.Referee(scenario, ex.BenchmarkConfig(), physics), world


def _line(a, b, n=60):
    return np.linspace(a, b, n)


def test_the_three_scores_disagree_where_they_should(score_room):
    referee, world = score_room
    # (a, b, c): through the glass pane: a waypoint in it, the disc touches it, the driven robot hits it
    glass = referee.score(0, 1, _line([0.5, 1.0], [5.5, 1.0]))
    assert (glass.invisible_hit, glass.disc_hit, glass.driven_hit, glass.success) == (True, True, True, False)
    # (b, c) only: along the block's top face at 0.10 m: no waypoint in an obstacle, but the disc scrapes it
    graze = referee.score(0, 1, _line([0.5, 3.101], [5.5, 3.101]))
    assert (graze.invisible_hit, graze.disc_hit, graze.driven_hit, graze.success) == (False, True, True, True)
    # (b) only: 0.19 m from the face; the driven disc (0.18 m) clears it, the raster disc score is conservative:
    # the face lies in row 60 (centre 3.025), the path in row 63 (centre 3.175), 0.15 m <= 0.18 m apart
    near = referee.score(0, 1, _line([0.5, 3.191], [5.5, 3.191]))
    assert (near.invisible_hit, near.disc_hit, near.driven_hit, near.reached) == (False, True, False, True)
    # none: through the open middle of the room, past the pane's end
    free = referee.score(0, 2, np.array([[0.5, 1.0], [2.6, 2.4], [5.5, 2.4], [5.5, 3.5]]))
    assert (free.invisible_hit, free.disc_hit, free.driven_hit, free.reached) == (False, False, False, True)
    # (a, b, c) on a table top: invisible to the lidar, hit by the robot
    table = referee.score(2, 1, _line([5.5, 3.5], [4.3, 1.0]))
    assert table.invisible_hit and table.disc_hit and table.driven_hit
    # which obstacles each plan entered: the pane is obstacles[1], the table obstacles[3] (labels are index + 1);
    # the straight line through the pane goes on through the table
    assert (glass.hit_obstacles, table.hit_obstacles, graze.hit_obstacles, free.hit_obstacles) == (
        (2, 4),
        (4,),
        (),
        (),
    )
    names = referee.scenario.obstacle_names
    assert names[2].startswith("obstacles[1] glass (glass pane)") and names[4].startswith(
        "obstacles[3] table"
    )


def test_obstacle_breakdown_counts_trips_and_distinct_plans(score_room):
    referee, _ = score_room
    glass = referee.score(0, 1, _line([0.5, 1.0], [5.5, 1.0]))
    table = referee.score(2, 1, _line([5.5, 3.5], [4.3, 1.0]))
    free = referee.score(0, 2, np.array([[0.5, 1.0], [2.6, 2.4], [5.5, 2.4], [5.5, 3.5]]))
    methods = [ex.MapMethod("a", "A", "a", None), ex.MapMethod("b", "B", "b", None)]
    rows = ex.trips.obstacle_breakdown(
        referee.scenario, methods, {"a": [glass, glass, table, free], "b": [free, table]}, "seed 0"
    )
    # a: the pane in 2 trips of one plan; the table in 3 trips of two plans. b: the table in one trip.
    assert [(r["obstacle"][:12], r["a_trips"], r["a_plans"], r["b_trips"], r["b_plans"]) for r in rows] == [
        ("obstacles[3]", 3, 2, 1, 1),
        ("obstacles[1]", 2, 1, 0, 0),
    ]
    text = ex.format_breakdown(rows, methods)
    assert "| seed 0 | obstacles[1] glass" in text and "2 (1) | 0 (0) |" in text


def test_success_and_spl_values(score_room):
    referee, _ = score_room
    safe = referee.safe_length(0, 2)
    straight = math.dist([0.5, 1.0], [5.5, 3.5])
    assert straight < safe < 1.3 * straight  # around the pane's end
    safe_path = referee._safe.plan(referee.scenario.goals[0], referee.scenario.goals[2])
    best = referee.score(0, 2, safe_path)
    assert best.success and not best.disc_hit and best.length == pytest.approx(safe)
    detour = np.array(
        [[0.5, 1.0], [0.5, 2.4], [4.9, 2.4], [4.9, 3.6], [5.5, 3.6], [5.5, 3.5]]
    )  # round the block
    slow = referee.score(0, 2, detour)
    assert slow.success and not slow.disc_hit and slow.length == pytest.approx(1.4 + 4.4 + 1.2 + 0.6 + 0.1)
    hit = referee.score(0, 1, _line([0.5, 1.0], [5.5, 1.0]))
    none = referee.score(0, 1, None)
    assert not none.planned and not none.success and none.driven_hit is None
    row = ex.trips.summarize(ex.PAPER_METHODS[0], [best, slow, hit, none], plan_time=0.4)
    assert row["trips"] == 4 and row["collisions"] == 1 and row["disc_collisions"] == 1
    assert row["driven_collisions"] == 1 and row["driven_collisions_pct"] == pytest.approx(100 / 3)
    assert row["no_plan"] == 1 and row["no_plan_pct"] == 25.0
    assert row["success_pct"] == 50.0  # best and slow
    assert row["spl"] == pytest.approx((1.0 + safe / slow.length + 0.0 + 0.0) / 4)
    assert row["plan_ms_per_trip"] == pytest.approx(100.0)


# ---------------------------------------------------------------------------------------------------------
# Inputs that lie (external maps) and trips without a plan


def _external(teaching_run, tmp_path, slam="slam.yaml", goals=None, **config):
    maps = teaching_run / "maps"
    return ex.external_scenario(
        maps / slam if isinstance(slam, str) else slam, {"laplace": maps / "laplace.yaml"},
        maps / "ground_truth.yaml", goals or maps / "goals.yaml", ex.BenchmarkConfig(**config),
    )  # fmt: skip


def _goals_file(path, base, extra):
    doc = yaml.safe_load(base.read_text())
    doc["goals"] += [{"name": n, "xy": [float(v) for v in xy]} for n, xy in extra]
    path.write_text(yaml.safe_dump(doc))
    return path


def test_external_goals_must_lie_in_known_free_reachable_space(teaching_run, tmp_path):
    from uncertnav_env.mapping.rosmap import read_ros_map
    from uncertnav_env.world.fileformat import WorldFileError
    from uncertnav_env.world.reachability import UnreachableGoalsWarning

    maps = teaching_run / "maps"
    slam = read_ros_map(maps / "slam.yaml")
    wall = slam.grid.cell_center(np.argwhere(slam.ros_values() == 100)[0])
    bad = _goals_file(tmp_path / "goals.yaml", maps / "goals.yaml", [("far", (500.0, 500.0)), ("wall", wall)])
    with pytest.raises(WorldFileError, match="goals.yaml: goals: unusable on the SLAM map") as info:
        _external(teaching_run, tmp_path, goals=bad)
    assert "'far': outside the SLAM map" in str(info.value) and "'wall': in an occupied cell" in str(
        info.value
    )
    with pytest.warns(UnreachableGoalsWarning, match="EXCLUDED 2 of"):
        scenario, _ = _external(teaching_run, tmp_path, goals=bad, allow_unreachable=True)
    assert "far" not in scenario.goal_names and len(scenario.goals) == len(scenario.goal_names) >= 2
    assert [e.split(":")[0] for e in scenario.excluded_goals] == ["goals[3] 'far'", "goals[4] 'wall'"]
    # a SLAM map read with negate: 1 (its image inverted): every goal lands in occupied space
    text = (maps / "slam.yaml").read_text().replace("negate: 0", "negate: 1")
    negated = tmp_path / "slam_negated.yaml"
    negated.write_text(text.replace("image: slam.pgm", f"image: {maps / 'slam.pgm'}"))
    with pytest.raises(WorldFileError, match=r"occupied cell .*negate: 1"):
        _external(teaching_run, tmp_path, slam=negated)


def test_trips_without_a_plan_are_a_column_a_warning_and_exit_0(teaching_run, tmp_path, capsys):
    from uncertnav_env.mapping.rosmap import RosMap, read_ros_map, write_ros_map

    maps = teaching_run / "maps"
    grid = read_ros_map(maps / "slam.yaml").grid
    write_ros_map(tmp_path / "wall.yaml", RosMap.from_ros_values(np.full(grid.shape, 100, np.int8), grid))
    args = external_args(maps, "--trips", 6, "--uncertainty-map", f"wall={tmp_path / 'wall.yaml'}")
    assert benchmark_main(args + ["--out", str(tmp_path / "a")]) == 0  # the wall map's result, not an error
    err = capsys.readouterr().err
    assert "warning: 6 of 6 trips (100.0%) on wall (external map) have no plan" in err
    rows = {r["key"]: r for r in json.loads((tmp_path / "a" / "results.json").read_text())["rows"]}
    assert rows["wall"]["no_plan"] == 6 and rows["wall"]["collisions"] == 0 and rows["slam"]["no_plan"] == 0
    table = (tmp_path / "a" / "table.md").read_text()
    assert "| wall | external map | 0 | 0.00% |" in table and "**Warning:** 6 of 6 trips" in table
    with open(tmp_path / "a" / "results.csv") as fh:
        assert [r["no_plan"] for r in csv.DictReader(fh)] == ["0", "6"]


# ---------------------------------------------------------------------------------------------------------
# Result folders: staged, swapped in at once, locked

KILLED_WRITER = """
import os, signal, sys
from uncertnav_env.collision.outdir import ResultFolder
folder = ResultFolder(sys.argv[1]).__enter__()
(folder.staging / "results.json").write_text("new")
os.kill(os.getpid(), signal.SIGKILL)  # after results.json, before the figures and maps/
"""


def _write_run(out, tag, maps=True):
    with ex.ResultFolder(out) as folder:
        for name in ("results.json", "table.md", "fig6_maps.png"):
            (folder.staging / name).write_text(tag)
        if maps:
            (folder.staging / "maps").mkdir()
            (folder.staging / "maps" / "slam.yaml").write_text(tag)
        folder.commit()


def _contents(out):
    return {p.relative_to(out).as_posix(): p.read_text() for p in sorted(out.rglob("*")) if p.is_file()}


def test_a_killed_run_leaves_the_previous_result_folder_whole(tmp_path):
    out = tmp_path / "collision"
    _write_run(out, "old")
    before = _contents(out)
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(out)], timeout=120)
    assert proc.returncode == -signal.SIGKILL
    assert _contents(out) == before  # no file of the killed run, none missing
    assert list(tmp_path.glob(".collision.staging-*"))  # its staging folder is left ...
    _write_run(
        out, "next", maps=False
    )  # ... and the stale lock does not block the next run, which removes it
    assert _contents(out) == {"results.json": "next", "table.md": "next", "fig6_maps.png": "next"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["collision"]  # no staging, old folder or lock left


def test_a_second_run_on_the_same_folder_fails_clearly(tmp_path):
    out = tmp_path / "collision"
    with ex.ResultFolder(out):
        with pytest.raises(ex.ResultFolderLocked, match="another uncertnav-benchmark run is writing"):
            ex.ResultFolder(out).__enter__()
        probe = "import sys; from uncertnav_env.collision.outdir import ResultFolder; ResultFolder(sys.argv[1]).__enter__()"
        proc = subprocess.run(
            [sys.executable, "-c", probe, str(out)], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode != 0 and "OutputLocked" in proc.stderr
    _write_run(out, "after")  # released


def test_result_folder_refuses_to_replace_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(
        ex.ResultFolderError, match=r"holds files that are not benchmark results \(notes.txt\)"
    ):
        ex.ResultFolder(tmp_path).__enter__()
    assert (tmp_path / "notes.txt").read_text() == "mine"
    with pytest.raises(ex.ResultFolderError, match="is not a folder"):
        ex.ResultFolder(tmp_path / "notes.txt").__enter__()
    with (
        pytest.raises(RuntimeError),
        ex.ResultFolder(tmp_path / "new") as folder,
    ):  # an error: nothing written
        (folder.staging / "results.json").write_text("partial")
        raise RuntimeError
    assert not (tmp_path / "new").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_result_folder_swap_without_renameat2(tmp_path, monkeypatch):
    from uncertnav_env.collision import outdir

    out = tmp_path / "collision"
    _write_run(out, "old")
    monkeypatch.setattr(outdir, "_exchange", lambda a, b: False)  # no atomic exchange: two renames
    _write_run(out, "new", maps=False)
    assert _contents(out) == {"results.json": "new", "table.md": "new", "fig6_maps.png": "new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["collision"]


# ---------------------------------------------------------------------------------------------------------
# Viewpoints of the mapping run and its coverage


_ROOM_WALL = {"kind": "wall", "points": [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]], "thickness": 0.1}
_ROOM_PANE = {"kind": "glass", "points": [[3, 0.05], [3, 2]], "mullion_spacing": 0, "thickness": 0.02}


def _view_world():
    """The score room's walls and pane, a table top 1 m off the south wall (room to view its south face), and a
    block flush against the north wall (its back face is not exposed)."""
    from uncertnav_env.world.fileformat import world_from_dict

    block = {"kind": "block", "polygon": [[1.0, 3.5], [2.0, 3.5], [2.0, 3.95], [1.0, 3.95]], "height": 1.0}
    table = {"kind": "table", "center": [4.6, 1.5], "size": [0.8, 0.8]}
    goals = [{"name": "w", "xy": [0.5, 1.0]}, {"name": "e", "xy": [5.5, 1.0]}]
    data = {"format": "uncertnav-world", "version": 1, "name": "views", "start": {"xy": [0.5, 0.5]}}
    return world_from_dict(data | {"obstacles": [_ROOM_WALL, _ROOM_PANE, table, block], "goals": goals})


@pytest.fixture(scope="module")
def view_world():
    from uncertnav_env.survey import viewpoints as vp
    from uncertnav_env.world.reachability import reachability

    world = _view_world()
    reach = reachability(world, 0.18, 0.05, 1.2)
    return world, reach, vp.solid_faces(world, reach, 1.2, 0.3, 0.1)


def test_exposed_faces_face_the_reachable_space(view_world):
    from uncertnav_env.survey import viewpoints as vp

    world, reach, faces = view_world
    assert len(faces) > 100 and np.allclose(np.hypot(*faces.normals.T), 1.0)
    # every exposed point has room for the robot in front of it and is on the outside of every solid
    front = faces.points + 0.3 * faces.normals
    assert reach.is_reachable(front).mean() > 0.95
    # the room's outer wall faces and the block's back face (0.05 m from the wall) are not exposed
    assert faces.points[:, 0].min() > 0.0 and faces.points[:, 1].max() < 3.96
    block = faces.obstacle == 3
    assert block.any() and not np.any(faces.normals[block, 1] > 0.5)
    # both sides of the pane and all four sides of the table top are exposed; the glass is invisible
    pane = (faces.obstacle == 1) & faces.invisible
    assert set(np.sign(faces.normals[pane, 0]).astype(int)) >= {-1, 1} and pane.sum() >= 30
    table_top = (faces.obstacle == 2) & faces.invisible
    assert len({tuple(np.round(n).astype(int)) for n in faces.normals[table_top]}) == 4
    assert vp.ViewpointConfig().faces == "invisible"


def test_greedy_cover_fills_every_need_and_stops_when_nothing_helps():
    from uncertnav_env.survey.viewpoints import greedy_cover

    # candidate 0 sees points 0 and 1, candidate 1 sees point 1 only, candidate 2 sees point 2 a little
    cand = np.array([0, 0, 1, 2])
    face = np.array([0, 1, 1, 2])
    gain = np.array([5.0, 5.0, 10.0, 1.0])
    chosen, used = greedy_cover(cand, face, gain, np.array([5.0, 8.0, 0.0]), 3)
    assert chosen == [0, 1]  # 10 from candidate 0, then the 3 point 1 still lacks from candidate 1
    assert used.tolist() == [5.0, 5.0, 3.0, 0.0]
    assert greedy_cover(cand, face, gain, np.zeros(3), 3)[0] == []


def test_plan_viewpoints_covers_a_deficit_and_records_only_what_it_needs(view_world):
    from uncertnav_env.sensing.lidar import Lidar
    from uncertnav_env.survey import viewpoints as vp

    world, reach, faces = view_world
    cfg = vp.ViewpointConfig()
    lidar = Lidar(world, robot_height=1.2)
    cands = vp.candidate_viewpoints(reach, cfg)
    pairs = vp.visibility(faces, cands, vp.SightLine(world, lidar), cfg)
    near, far = cfg.view_range
    assert np.all((pairs[2] >= near) & (pairs[2] <= far) & (pairs[3] >= math.cos(cfg.max_incidence) - 1e-9))
    per_scan = vp.hits_per_scan(pairs[2], pairs[3], 128, lidar.config.fov, 0.05)
    assert per_scan[0] == pytest.approx(128 * 0.05 * pairs[3][0] / (lidar.config.fov * pairs[2][0]))
    need = np.where((faces.obstacle == 1) & faces.invisible, 20.0, 0.0)  # the pane lacks 20 beams per cell
    views = vp.plan_viewpoints(faces, cands, pairs, per_scan, need, cfg)
    assert 1 <= len(views) <= 6 and all(1 <= v.scans <= cfg.dwell_scans for v in views)
    # every pane point gets its 20 beams from the chosen viewpoints' scans
    got = np.zeros(len(faces))
    for v in views:
        mine = np.all(cands[pairs[0]] == v.xy, axis=1)
        np.add.at(got, pairs[1][mine], per_scan[mine] * v.scans)
    viewable = np.zeros(len(faces), dtype=bool)
    viewable[pairs[1]] = True
    assert np.all(got[(need > 0) & viewable] >= 20.0 - 1e-9)
    # each viewpoint's sweep is centred on its points: the pane at x = 3 lies ahead of it
    for v in views:
        toward = np.array([3.0 - v.xy[0], 1.0 - v.xy[1]])
        assert np.cos(v.heading - math.atan2(toward[1], toward[0])) > 0.5


def test_required_hits_is_the_fewest_peak_votes_past_the_threshold():
    from uncertnav_env.survey.viewpoints import peak_vote, required_hits

    n, vote = required_hits(0.01, 0.75), peak_vote(0.01)
    assert 0 < vote <= 0.01 * math.log(0.97 / 0.03)
    assert n * vote >= math.log(3.0) > (n - 1) * vote
    assert required_hits(0.02, 0.75) == math.ceil(n / 2) or required_hits(0.02, 0.75) == math.ceil(n / 2) + 1


def test_viewpoint_rounds_make_the_invisible_faces_lethal_in_the_oracle_map():
    """The goal tour alone sees the pane's far side only at grazing angles; planned viewpoints fix it."""
    from uncertnav_env.collision import mapping_run as mr
    from uncertnav_env.robot import RobotConfig
    from uncertnav_env.sensing.lidar import Lidar
    from uncertnav_env.survey import viewpoints as vp

    world, robot = _view_world(), RobotConfig()
    lidar = Lidar(world, robot_height=robot.height)
    grid = GridSpec.around(world.bounds, 0.05, margin=0.5)
    passing = {}
    for rounds in (0, 2):
        cfg = ex.BenchmarkConfig(viewpoints=vp.ViewpointConfig(rounds=rounds))
        run = mr.record_mapping_run(world, lidar, robot, grid, cfg, np.random.default_rng(0))
        lo = mr.oracle_log_odds(run.poses, lidar, run.y, grid, cfg)
        ok = vp.face_peak(run.faces, lo, grid) >= math.log(3.0)
        passing[rounds] = ok[run.faces.invisible].mean()
        assert (len(run.viewpoints) > 0) == (rounds > 0 and passing.get(0, 1.0) < 1.0)
    assert passing[2] >= 0.99 and passing[2] > passing[0]


def test_procedural_floors_are_held_out_and_bad_methods_name_the_known_ones(capsys, tmp_path):
    from uncertnav_env.collision.run import held_out_floor
    from uncertnav_env.world.generate.config import TRAIN_FLOOR_SEED_BASE

    a, b = held_out_floor(3, 0), held_out_floor(3, 1)
    assert a.name != b.name and held_out_floor(3, 0).name == a.name
    with pytest.raises(ValueError, match="never trained on|training data"):
        held_out_floor(TRAIN_FLOOR_SEED_BASE, 0)
    assert benchmark_main(["--methods", "laplace", "nope", "--out", str(tmp_path / "o")]) == 2
    assert "unknown 'nope'; known: slam," in capsys.readouterr().err
