"""The package version rows and cells are keyed by (benchmarks/runner/provenance.py): a git tree id that named
hyperparameter entries leave alone, and the renaming of rows on file when that definition changes."""

import subprocess
from pathlib import Path

import pytest

from runner import provenance
from runner.reporting import write_rows
from runner.store import ResultStore
from sb3_slil.common import zoo_config

REPOSITORY = Path(__file__).resolve().parent.parent
SLIL_YML = "# slil hyperparameters\ndefault: &d\n  n_envs: 1\nHopper-v4:\n  <<: *d\n  n_timesteps: 1000\n"
GAIL_HEADER = "# gail hyperparameters: named entries only\n"


def _git(root, *args):
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=root, check=True,
                          capture_output=True, text=True).stdout.strip()


@pytest.fixture
def repo(tmp_path):
    """A git repository with a tiny sb3_slil/ (one module, one hyperparameters file), committed."""
    (tmp_path / "sb3_slil" / "data" / "hyperparams").mkdir(parents=True)
    (tmp_path / "sb3_slil" / "module.py").write_text("x = 1\n")
    (tmp_path / "sb3_slil" / "data" / "hyperparams" / "slil.yml").write_text(SLIL_YML)
    _git(tmp_path, "init", "-q")
    _commit(tmp_path)
    return tmp_path


def _commit(root):
    _git(root, "add", "-A")
    _git(root, "commit", "-q", "-m", "change")


def _tree(root):
    return _git(root, "rev-parse", "HEAD:sb3_slil")[:7]


def test_without_named_entries_undoes_write_entry(tmp_path):
    path = tmp_path / "slil.yml"
    path.write_text(SLIL_YML)
    zoo_config.write_entry(path, "Hopper-v4-tuned", {"learning_rate": 1e-4}, comment=("tuned",))
    zoo_config.write_entry(path, "Walker2d-v4-tuned", {"n_epochs": 5})
    assert path.read_text() != SLIL_YML
    assert provenance.without_named_entries(path.read_text()) == SLIL_YML
    zoo_config.write_entry(path, "Hopper-v4-tuned", {"learning_rate": 3e-4}, replace=True)  # moved to the end
    assert provenance.without_named_entries(path.read_text()) == SLIL_YML
    assert provenance.without_named_entries(SLIL_YML + "\n\n") == SLIL_YML + "\n\n"  # no block: as it is

    named_only = tmp_path / "gail.yml"
    zoo_config.write_entry(named_only, "Walker2d-v4-tuned", {"n_epochs": 5}, header=GAIL_HEADER)
    assert provenance._implicit_settings(named_only.read_text()) is None


def test_without_named_entries_refuses_a_cut_block():
    with pytest.raises(ValueError, match="# <<< Walker2d-v4-tuned"):
        provenance.without_named_entries(SLIL_YML + "\n# >>> Walker2d-v4-tuned: written\nWalker2d-v4-tuned: {}\n")


def test_tree_hash_is_gits():
    for tree in ("HEAD:sb3_slil", "HEAD:sb3_slil/data", "HEAD:tests"):
        assert provenance._tree_hash(provenance._ls_tree(tree, REPOSITORY)) == _git(REPOSITORY, "rev-parse", tree)


def test_named_entries_leave_the_version_alone(repo):
    before = provenance.package_version(root=repo)
    assert before == _tree(repo)  # a tree without named entries keeps its git id

    folder = repo / "sb3_slil" / "data" / "hyperparams"
    zoo_config.write_entry(folder / "slil.yml", "Walker2d-v4-tuned", {"n_epochs": 5})
    assert not provenance._dirty(repo)  # as `tune.py write` leaves it: unstaged
    zoo_config.write_entry(folder / "gail.yml", "Walker2d-v4-tuned", {"n_epochs": 5}, header=GAIL_HEADER)
    _git(repo, "add", "-A")
    assert not provenance._dirty(repo)  # staged, a named-only file included
    _commit(repo)
    assert _tree(repo) != before
    assert provenance.package_version(root=repo) == before
    assert provenance.renamed_version(_tree(repo), repo) == before

    (folder / "slil.yml").write_text((folder / "slil.yml").read_text().replace("n_timesteps: 1000",
                                                                                 "n_timesteps: 2000"))
    assert provenance._dirty(repo)  # an entry read by env id is a change
    _commit(repo)
    assert provenance.package_version(root=repo) not in (before, _tree(repo))

    changed = provenance.package_version(root=repo)
    (repo / "sb3_slil" / "module.py").write_text("x = 1  # a comment is a change too\n")
    assert provenance._dirty(repo)
    _commit(repo)
    assert provenance.package_version(root=repo) != changed


def test_renamed_version_keeps_what_git_cannot_resolve(repo):
    for version in ("abc1234+dirty", "unknown", "", "1234567"):
        assert provenance.renamed_version(version, repo) == version


def _store(tmp_path, rows):
    store = ResultStore(tmp_path, "exp")
    write_rows(store.path, rows)
    return store


def test_rekey_renames_rows_and_refuses_a_collision(tmp_path):
    rows = [{"cell_id": "a", "package": "old", "env_steps": "10", "value": "1"},
            {"cell_id": "a", "package": "old", "env_steps": "10", "value": "1.5"},  # two rows of an evaluation
            {"cell_id": "b", "package": "new", "env_steps": "10", "value": "2"},
            {"cell_id": "c", "package": "other", "env_steps": "10", "value": "3"}]
    store = _store(tmp_path, rows)
    assert store.rekey(lambda v: "new" if v == "old" else v) == {"old": "new"}
    assert [r["package"] for r in store.rows()] == ["new", "new", "new", "other"]
    assert store.done_ids("new") == {"a", "b"}

    colliding = _store(tmp_path, [*rows, {**rows[0], "package": "new"}])  # cell a on file at both versions
    before = colliding.path.read_text()
    with pytest.raises(ValueError, match="cell a has rows of versions new, old"):
        colliding.rekey(lambda v: "new" if v == "old" else v)
    assert colliding.path.read_text() == before  # nothing written


def test_sweep_rekey_packages_flag(tmp_path, monkeypatch, capsys):
    import sweep

    rows = [{"experiment": "smoke", "cell_id": "a", "package": "old", "env_steps": "10"}]
    write_rows(tmp_path / "smoke.csv", rows)
    monkeypatch.setattr(provenance, "renamed_version", lambda v, root=None: "new" if v == "old" else v)
    monkeypatch.setenv("SB3_SLIL_SWEEP_PACKAGE", "new")
    assert sweep.main(["smoke", "--rekey-packages", "--dry-run", "--results-dir", str(tmp_path)]) == 0
    assert "rows of package old are now keyed new" in capsys.readouterr().err
    assert [r["package"] for r in ResultStore(tmp_path, "smoke").rows()] == ["new"]


def test_what_is_not_a_named_entry_stays_in_the_version(repo):
    folder = repo / "sb3_slil" / "data" / "hyperparams"
    before = provenance.package_version(root=repo)
    # a block under a key an env id could be is read by env id: it counts
    zoo_config.write_entry(folder / "slil.yml", "Swimmer-v4", {"n_epochs": 5})
    assert provenance._dirty(repo)
    _commit(repo)
    with_env_entry = provenance.package_version(root=repo)
    assert with_env_entry != before

    # a comment that looks like a block's first line, and a comment-only file: text as it is, no failure
    (folder / "slil.yml").write_text((folder / "slil.yml").read_text() + "# >>> note: not a block\n")
    (folder / "notes.yml").write_text("# only a comment\n")
    _commit(repo)
    assert provenance.package_version(root=repo) == _tree(repo)


def test_a_rename_into_the_hyperparameters_folder_is_a_change(repo):
    # a module whose text is a named entry only: at its new path it reads as nothing, so only its old path
    # (the rename's source) shows the change
    module = repo / "sb3_slil" / "module.py"
    module.unlink()
    zoo_config.write_entry(module, "Walker2d-v4-tuned", {"n_epochs": 5}, header=GAIL_HEADER)
    _commit(repo)
    _git(repo, "mv", "sb3_slil/module.py", "sb3_slil/data/hyperparams/module.yml")
    assert "R  sb3_slil/module.py -> " in _git(repo, "status", "--porcelain")
    assert provenance._dirty(repo)


def test_a_version_declared_the_same_is_keyed_as_the_earlier_one(repo, monkeypatch):
    before = provenance.package_version(root=repo)
    (repo / "sb3_slil" / "module.py").write_text("x = 1  # a fix on a path no cell takes\n")
    _commit(repo)
    changed = provenance.package_version(root=repo)
    assert changed != before
    monkeypatch.setitem(provenance.SAME_AS, changed, (before, "the test's reason"))
    assert provenance.package_version(root=repo) == before
    assert provenance.renamed_version(_tree(repo), repo) == before  # a row keyed by the new tree is renamed too
    # a version computed without named entries is no git tree: declared, it is renamed all the same
    monkeypatch.setitem(provenance.SAME_AS, "abc1234", (before, "the test's reason"))
    assert provenance.renamed_version("abc1234", repo) == before
    monkeypatch.setitem(provenance.SAME_AS, before, (changed, "a cycle"))
    with pytest.raises(ValueError, match="cycle"):
        provenance.package_version(root=repo)


def test_declared_versions_point_at_others():
    for version, (earlier, why) in provenance.SAME_AS.items():
        assert earlier != version and why.strip()
        assert provenance.declared_version(version) != version


def test_e28983b_is_declared_bfb95fc_only_while_git_says_they_differ_by_a_comments_line_wrap():
    """The learner ceiling's seed 0 and Reacher4's mixture cells ran at e28983b; they count as done at bfb95fc
    only because the two trees differ in nothing a cell reads."""
    import subprocess

    first, other = "e28983b", "bfb95fc"
    assert provenance.SAME_AS[first][0] == other
    root = Path(provenance.__file__).resolve().parents[2]
    # the versions are git ids of sb3_slil/'s tree, so the paths are the package's own
    diff = subprocess.run(["git", "diff", "--numstat", first, other], cwd=root, capture_output=True, text=True)
    if diff.returncode != 0:
        pytest.skip(f"git objects {first}/{other} not in this clone: {diff.stderr.strip()}")
    changed = {line.split("\t")[2] for line in diff.stdout.splitlines()}
    assert changed <= {"tasks/__init__.py"}
    if changed:  # the comment's rewrap: the same words out as in
        command = ["git", "diff", "--word-diff=porcelain", first, other, "--", "tasks/__init__.py"]
        words = subprocess.run(command, cwd=root, capture_output=True, text=True, check=True).stdout.splitlines()
        removed = " ".join(line[1:] for line in words if line.startswith("-") and not line.startswith("---"))
        added = " ".join(line[1:] for line in words if line.startswith("+") and not line.startswith("+++"))
        assert removed.split() == added.split()


def test_c5e9fad_is_declared_bfb95fc_only_while_it_changes_the_gail_and_argument_check_files():
    """c5e9fad adds an off-by-default gradient penalty to GAIL; every seed's cells of the tuned comparison count
    as one version only because no other file of the package changed."""
    import subprocess

    assert provenance.declared_version("c5e9fad") == "bfb95fc"
    root = Path(provenance.__file__).resolve().parents[2]
    before, after = "5670be3", "b127ce6"  # sb3_slil/'s git trees of 96438e1 and c5e9fad (named entries in)
    diff = subprocess.run(["git", "diff", "--name-only", before, after], cwd=root, capture_output=True, text=True)
    if diff.returncode != 0:
        pytest.skip(f"git objects {before}/{after} not in this clone: {diff.stderr.strip()}")
    assert set(diff.stdout.split()) == {"baselines/common.py", "baselines/gail.py", "baselines/gail_penalty.py",
                                        "baselines/gpril.py", "common/checks.py"}
    for tree, version in ((before, "96438e1"), (after, "c5e9fad")):
        assert provenance._tree_version(tree, root) == version


#: a version declared bfb95fc because it changes one file no existing cell builds from: (version, sb3_slil/'s git
#: tree before and after it, named entries in, and the one file that changed), with why no cell trains otherwise
ONE_FILE_CHANGES = [
    # d786200 adds a sampler that only benchmarks/tune.py --search uses
    ("d786200", "b127ce6", "15922b1", "zoo.py"),
    # c287f0a adds SLIL's bc_in_ppo_update, off the default path (True trains as before): only a cell that sets it
    # False, whose id then names it, uses it
    ("c287f0a", "b12583e", "538c308", "slil/slil.py"),
]


@pytest.mark.parametrize("version, before, after, changed", ONE_FILE_CHANGES)
def test_a_one_file_change_is_declared_bfb95fc_only_while_that_file_alone_changed(version, before, after, changed):
    """The tuned comparison's running seeds stay one version only because no file a cell builds from changed."""
    import subprocess

    assert provenance.declared_version(version) == "bfb95fc"
    root = Path(provenance.__file__).resolve().parents[2]
    diff = subprocess.run(["git", "diff", "--name-only", before, after], cwd=root, capture_output=True, text=True)
    if diff.returncode != 0:
        pytest.skip(f"git objects {before}/{after} not in this clone: {diff.stderr.strip()}")
    assert diff.stdout.split() == [changed]
    assert provenance._tree_version(after, root) == version
