"""A run's commit: "-dirty" where what it is computed from differs from HEAD, and only there."""

import subprocess

from ablate.identity import git_commit


def git(root, *args):
    return subprocess.run(["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                          capture_output=True, text=True, check=True).stdout.strip()


def test_a_run_is_dirty_for_changed_code_or_configuration_but_not_for_a_study_bundle_in_the_checkout(tmp_path):
    for name in ("ablate/engine.py", "conf/config.yaml", "docs/results/study/runs.json", "README.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("v1\n")
    git(tmp_path, "init", "-q")
    git(tmp_path, "add", ".")
    git(tmp_path, "commit", "-qm", "one")
    head = git(tmp_path, "rev-parse", "HEAD")
    assert git_commit(tmp_path) == head
    (tmp_path / "docs/results/study/runs.json").write_text("a round's runs\n")  # what ablate-decide writes
    (tmp_path / "README.md").write_text("v2\n")
    (tmp_path / "notes.txt").write_text("untracked\n")
    assert git_commit(tmp_path) == head
    (tmp_path / "conf/config.yaml").write_text("v2\n")
    assert git_commit(tmp_path) == head + "-dirty"
    git(tmp_path, "checkout", "--", "conf")
    (tmp_path / "ablate/engine.py").write_text("v2\n")
    assert git_commit(tmp_path) == head + "-dirty"


def test_outside_a_repository_the_commit_is_unknown(tmp_path):
    assert git_commit(tmp_path) == "unknown"
