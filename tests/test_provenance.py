"""Every result names what made it: package version, git commit (with a dirty flag) and weights sha256."""

import hashlib
import json
import subprocess

import pytest

from uncertnav_env import provenance as prov
from uncertnav_env.evaluation import env_provenance, evaluate
from uncertnav_env.models.registry import weights_files


def _git(repo, *args):
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_weights_are_named_by_file_folder_and_sha256():
    files = weights_files(["laplace+", "oracle", None, "laplace+", "mc_dropout"])
    assert [f.name for f in files] == [
        "laplace+.pt",
        "mc_dropout.pt",
    ]  # no weights for oracle/None, once each
    record = prov.provenance(files)
    assert record["package"] == "uncertnav_env" and record["version"] == prov.package_version() != "unknown"
    for f in files:
        entry = record["weights"][f.name]
        assert entry == {"sha256": hashlib.sha256(f.read_bytes()).hexdigest(), "folder": "shipped"}


def test_weights_in_another_folder_name_that_folder(tmp_path):
    (tmp_path / "laplace.pt").write_bytes(b"not really weights")
    record = prov.provenance(weights_files(["laplace"], tmp_path))
    assert record["weights"] == {
        "laplace.pt": {"sha256": hashlib.sha256(b"not really weights").hexdigest(), "folder": str(tmp_path)}
    }


def test_commit_and_dirty_flag_follow_the_checkout(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "uncertnav_env").mkdir(parents=True)
    (repo / "pyproject.toml").write_text("[project]\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "pyproject.toml")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "one")
    head = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout
    monkeypatch.setattr(prov, "_ROOT", repo)
    assert prov.git_state() == (head.strip(), False)
    (repo / "untracked.txt").write_text("x")  # untracked files do not make a checkout dirty
    assert prov.git_state() == (head.strip(), False)
    for name in ("benchmarks/results/r.json", "docs/d.md", "NOTES.md"):  # results and docs: not code
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        (repo / name).write_text("1")
        _git(repo, "add", name)
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "two")
    head = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout
    for name in ("benchmarks/results/r.json", "docs/d.md", "NOTES.md"):
        (repo / name).write_text("2")
    assert prov.git_state() == (head.strip(), False)
    (repo / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    assert prov.git_state() == (head.strip(), True)


def test_an_installed_package_is_not_a_checkout(tmp_path, monkeypatch):
    site = tmp_path / "venv" / "site-packages"  # inside no git checkout at all
    site.mkdir(parents=True)
    monkeypatch.setattr(prov, "_ROOT", site)
    assert prov.git_state() == (prov.NOT_A_CHECKOUT, None)
    repo = tmp_path / "checkout"  # a venv inside someone's checkout: the checkout is not the package's
    (repo / ".venv" / "site-packages").mkdir(parents=True)
    _git(repo, "init", "-q")
    monkeypatch.setattr(prov, "_ROOT", repo / ".venv" / "site-packages")
    assert prov.git_state() == (prov.NOT_A_CHECKOUT, None)


@pytest.mark.parametrize("uncertainty", [None, "laplace"])
def test_an_evaluation_records_the_weights_of_its_channels(tmp_path, uncertainty):
    kwargs = (
        {"max_episode_steps": 5}
        if uncertainty is None
        else {"max_episode_steps": 5, "uncertainty": uncertainty}
    )
    paths = evaluate("random", "UncertNavTeaching-v0", episodes=1, env_kwargs=kwargs).write(tmp_path / "e")
    record = json.loads(paths["json"].read_text())["setup"]["provenance"]
    assert record == env_provenance("UncertNavTeaching-v0", kwargs)
    assert sorted(record["weights"]) == ([] if uncertainty is None else ["laplace.pt"])
    assert record["commit"] == prov.git_state()[0]


def test_provenance_is_taken_when_the_run_starts(monkeypatch):
    """A run records the code it started with, not what the checkout holds when it ends."""
    import uncertnav_env.evaluation as evaluation

    started = []
    run_episode = evaluation._run_episode
    monkeypatch.setattr(evaluation, "_run_episode", lambda *a: started.append(1) or run_episode(*a))
    monkeypatch.setattr(prov, "git_state", lambda: ("after" if started else "before", False))
    result = evaluate("random", "UncertNavTeaching-v0", episodes=1, env_kwargs={"max_episode_steps": 3})
    assert started and result.setup["provenance"]["commit"] == "before"


def test_an_evaluation_records_the_weights_of_its_plan_map():
    """A waypoint planned on a learned map depends on that estimator's weights even without its channels."""
    kwargs = {"max_episode_steps": 5, "waypoint": 0.5, "waypoint_map": "gaussian+", "uncertainty": "laplace"}
    record = evaluate("random", "UncertNavRoomTask-v0", episodes=1, env_kwargs=kwargs).setup["provenance"]
    assert record == env_provenance("UncertNavRoomTask-v0", kwargs)
    assert sorted(record["weights"]) == ["gaussian+.pt", "laplace.pt"]
