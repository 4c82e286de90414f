"""The collision benchmark: trip sequences, statistics, scoring, and an end-to-end run on the teaching world whose
table must agree with its CSV/JSON, and whose written ROS maps reproduce the paper's metric in external mode."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from uncertnav_env import collision as ex
from uncertnav_env.cli import benchmark_main, update_readme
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
        ["--world", "teaching_room", "--trips", "12", "--trip-order", "paper", "--out", str(out)]
    )
    assert code == 0
    return out


def test_benchmark_end_to_end_table_matches_csv_and_json(teaching_run, capsys):
    rows = json.loads((teaching_run / "results.json").read_text())["rows"]
    with open(teaching_run / "results.csv") as fh:
        csv_rows = list(csv.DictReader(fh))
    lines = (teaching_run / "table.md").read_text().splitlines()
    table = [line for line in lines if line.startswith("| ")][1:]  # rows below the header
    assert [r["key"] for r in rows] == [m.key for m in ex.PAPER_METHODS + ex.EXTRA_METHODS]
    assert len(csv_rows) == len(rows) == len(table)
    for r, c, line in zip(rows, csv_rows, table, strict=True):
        cells = [x.strip() for x in line.strip("|").split("|")]
        assert cells[0] == r["map"] and cells[1] == r["model"]
        assert int(cells[2]) == r["collisions"] == int(c["collisions"])
        assert cells[3] == f"{r['collisions_pct']:.2f}%"
        assert r["trips"] == 12
        assert 0 <= r["collisions"] <= r["disc_collisions"] + r["collisions"]
        assert 0.0 <= r["spl"] <= 1.0
    for name in ("fig6_maps.png", "fig7_paths.png"):
        assert (teaching_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_oracle_map_avoids_every_invisible_obstacle(teaching_run):
    rows = {r["key"]: r for r in json.loads((teaching_run / "results.json").read_text())["rows"]}
    assert rows["oracle"]["collisions"] == 0
    assert rows["oracle"]["no_plan"] == 0


def test_external_mode_on_written_maps_reproduces_the_paper_metric(teaching_run, tmp_path):
    maps = teaching_run / "maps"
    args = ["--slam-map", str(maps / "slam.yaml"), "--ground-truth", str(maps / "ground_truth.yaml")]
    args += [
        "--goals",
        str(maps / "goals.yaml"),
        "--trips",
        "12",
        "--trip-order",
        "paper",
        "--out",
        str(tmp_path),
    ]
    for key in ("laplace", "oracle"):
        args += ["--uncertainty-map", f"{key}={maps / (key + '.yaml')}"]
    assert benchmark_main(args) == 0
    sim = {r["key"]: r for r in json.loads((teaching_run / "results.json").read_text())["rows"]}
    ext = {r["key"]: r for r in json.loads((tmp_path / "results.json").read_text())["rows"]}
    assert set(ext) == {"slam", "laplace", "oracle"}
    for key in ext:
        assert ext[key]["collisions"] == sim[key]["collisions"]
        assert ext[key]["no_plan"] == sim[key]["no_plan"]
        assert "driven_collisions" not in ext[key]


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


def test_update_readme_rewrites_only_the_results_block(teaching_run, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# title\n\n<!-- results:start -->\nold\n<!-- results:end -->\n\ntail\n")
    paths = {k: teaching_run / f for k, f in [("json", "results.json"), ("csv", "results.csv"),
             ("table", "table.md"), ("fig_maps", "fig6_maps.png"), ("fig_paths", "fig7_paths.png")]}  # fmt: skip
    # paths must lie below the README's folder
    local = {}
    for k, p in paths.items():
        local[k] = tmp_path / p.name
        local[k].write_bytes(p.read_bytes())
    update_readme(readme, "| table |\n", local)
    text = readme.read_text()
    assert text.startswith("# title\n") and text.endswith("\n\ntail\n")
    assert "old" not in text and "| table |" in text and "fig6_maps.png" in text


def test_several_seeds_add_pooled_rows(teaching_run, tmp_path):
    maps = teaching_run / "maps"
    args = ["--slam-map", str(maps / "slam.yaml"), "--ground-truth", str(maps / "ground_truth.yaml")]
    args += ["--goals", str(maps / "goals.yaml"), "--trips", "7", "--seeds", "3", "4", "--out", str(tmp_path)]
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
    assert [m.key for m in ex.BenchmarkConfig().methods] == [
        m.key for m in ex.PAPER_METHODS + ex.EXTRA_METHODS
    ]
