"""Every result under benchmarks/results/ says what made it: it carries its own provenance, it is archived with a
``weights.json``, or ``benchmarks/results/provenance.json`` (``benchmarks/result_provenance.py``) indexes it.
The files checked are those git tracks and those it would track (untracked, not ignored): a new result fails
the check before it is committed."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import pytest
import result_provenance as rp


def _git(repo: Path, *args: str) -> str:
    done = subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True)
    return done.stdout.strip()


def _commit(repo: Path, message: str) -> str:
    _git(repo, "add", "-A")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", message)
    return _git(repo, "rev-parse", "HEAD")


def _write(repo: Path, path: str, content: object) -> None:
    (repo / path).parent.mkdir(parents=True, exist_ok=True)
    text = content if isinstance(content, str) else json.dumps(content)
    (repo / path).write_text(text)


def test_every_result_file_of_this_checkout_says_what_made_it():
    if not rp.is_checkout(rp.ROOT):
        pytest.skip("not a git checkout: nothing is tracked")
    problems = rp.coverage_problems(rp.ROOT)
    assert problems == [], "\n".join([*problems, "refresh the index: python benchmarks/result_provenance.py"])


@pytest.mark.timeout(60)
def test_the_index_names_commit_and_weights_and_catches_a_result_without_provenance(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    _write(repo, f"{rp.WEIGHTS}/laplace.pt", "weights one")
    res = rp.RESULTS
    # an old benchmark folder (one result) and a loose JSON with the figure it names beside it
    _write(repo, f"{res}/old/results.json", {"meta": {"config": {"weights_dir": None, "methods": [
        {"key": "laplace", "estimator": "laplace"}, {"key": "slam", "estimator": None}]}}})  # fmt: skip
    _write(repo, f"{res}/old/table.md", "| a |\n")
    table1 = {"figure": f"{res}/fig.png", "sets": {"v": {"models": {"laplace": {}}}}}  # Table I's layout
    _write(repo, f"{res}/table1.json", table1)
    _write(repo, f"{res}/fig.png", "png")
    # results that carry their own provenance, and an archived one
    _write(repo, f"{res}/new/results.json", {"meta": {"provenance": {"commit": "x"}}})
    _write(repo, f"{res}/new/fig6_maps.png", "png")
    _write(repo, f"{res}/rl/run/train.json", {"provenance": {"commit": "x"}})
    _write(repo, f"{res}/rl/run/eval/final.csv", "a,b\n")
    _write(repo, f"{res}/archive/abc1234/weights.json", {"weights": []})
    _write(repo, f"{res}/archive/abc1234/rl/x.json", {})
    first = _commit(repo, "results")
    _write(repo, f"{rp.WEIGHTS}/laplace.pt", "weights two")  # the weights change later
    # a result whose env had no estimator
    _write(repo, f"{res}/rl/laser.json", {"env_kwargs": {"collision": "continue"}})
    second = _commit(repo, "new weights")

    index = rp.build_index(repo)
    entries = {e["path"]: e for e in index["results"]}
    assert list(entries) == [f"{res}/old", f"{res}/rl/laser.json", f"{res}/table1.json"]
    old = entries[f"{res}/old"]
    assert old["files"] == [f"{res}/old/results.json", f"{res}/old/table.md"] and old["commit"] == first
    assert old["weights_shipped_at_commit"] == {"laplace.pt": hashlib.sha256(b"weights one").hexdigest()}
    assert old["estimators_used"] == ["laplace"] and old["estimators_from"] == ["methods[].estimator"]
    assert old["weights_used"] == {"laplace.pt": {"sha256": old["weights_shipped_at_commit"]["laplace.pt"],
                                                  "folder": "shipped"}}  # fmt: skip
    table = entries[f"{res}/table1.json"]
    assert table["files"] == [f"{res}/fig.png", f"{res}/table1.json"]
    assert table["weights_used"] == {"laplace.pt": {"sha256": None, "folder": "not recorded"}}
    laser = entries[f"{res}/rl/laser.json"]
    assert laser["commit"] == second and laser["estimators_used"] == [] and laser["weights_used"] == {}
    assert laser["weights_shipped_at_commit"] == {"laplace.pt": hashlib.sha256(b"weights two").hexdigest()}
    assert rp.build_index(repo) == index  # deterministic

    assert rp.coverage_problems(repo) == [f"{res}/{p}: records no provenance and {rp.INDEX} does not index it"
                                          for p in ("fig.png", "old/results.json", "old/table.md",
                                                    "rl/laser.json", "table1.json")]  # fmt: skip
    _write(repo, rp.INDEX, index)
    assert rp.coverage_problems(repo) == []
    _write(repo, f"{res}/added.json", {"rows": []})  # a new result without provenance, not committed yet
    _write(repo, f"{res}/.added.json.lock", "")  # hidden: a lock, never a result
    assert rp.coverage_problems(repo) == [
        f"{res}/added.json: records no provenance and {rp.INDEX} does not index it"
    ]
    added = rp.build_index(repo)["results"][0]
    assert added["path"] == f"{res}/added.json" and (added["commit"], added["date"]) == ("uncommitted", None)
    assert added["weights_shipped_at_commit"] == laser["weights_shipped_at_commit"]  # the working tree's
    (repo / res / "added.json").unlink()
    # regenerated with provenance: the index is stale
    _write(repo, f"{res}/old/results.json", {"meta": {"provenance": {"commit": "y"}}})
    assert rp.coverage_problems(repo) == [
        f"{res}/old/results.json: has provenance of its own or its folder's, yet {rp.INDEX} indexes it",
        f"{res}/old/table.md: has provenance of its own or its folder's, yet {rp.INDEX} indexes it",
    ]
    (repo / res / "table1.json").unlink()
    assert f"{res}/table1.json: named by {rp.INDEX}, does not exist" in rp.coverage_problems(repo)


def test_an_archived_file_needs_the_weights_json_of_its_commit_folder():
    files = {f"{rp.ARCHIVE}/abc/weights.json", f"{rp.ARCHIVE}/abc/r.json", f"{rp.ARCHIVE}/def/r.json"}
    assert rp.archive_problem(f"{rp.ARCHIVE}/abc/r.json", files) is None
    assert rp.archive_problem(f"{rp.ARCHIVE}/README.md", files) is None
    assert rp.archive_problem(f"{rp.ARCHIVE}/def/r.json", files) == (
        f"{rp.ARCHIVE}/def/r.json: archived, but {rp.ARCHIVE}/def/weights.json does not exist"
    )


def test_estimators_are_read_from_the_fields_that_name_them():
    names, fields = rp.named_estimators({
        "runs": [{"env_kwargs": {"uncertainty": "laplace+", "weights": "/tmp/w"}}, {"env_kwargs": {}}],
        "meta": {"config": {"weights_dir": None, "methods": [{"estimator": "gaussian"}, {"estimator": "oracle"}]}},
        "estimators": ["mc_dropout"],
        "rows": [{"channels": "laser"}, {"channels": "hallucination"}],
        "note": "laplace",  # free text names nothing
    })  # fmt: skip
    assert names == {"laplace+": {"/tmp/w"}, "gaussian": {"shipped"}, "oracle": {"shipped"},
                     "mc_dropout": {"not recorded"}, "hallucination": {"not recorded"}}  # fmt: skip
    assert fields == {"env_kwargs.uncertainty", "methods[].estimator", "estimators", "channels"}


def test_a_bad_out_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "missing" / "provenance.json"
    with pytest.raises(SystemExit) as exit_:
        rp.main(["--out", str(out)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err == f"result_provenance.py: error: --out {out}: its parent folder {out.parent} does not exist\n"


def test_outside_a_checkout_it_says_so_and_writes_nothing(tmp_path, monkeypatch, capsys):
    plain = tmp_path / "plain"  # a copy of the files without git
    plain.mkdir()
    monkeypatch.setattr(rp, "ROOT", plain)
    out = tmp_path / "provenance.json"
    with pytest.raises(SystemExit) as exit_:
        rp.main(["--out", str(out)])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == (
        f"result_provenance.py: error: {plain} is not the top of a git checkout: the index names commits\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]
