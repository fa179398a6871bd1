"""What made a number: the command, the code (commit, and the package version cells and rows are keyed by) and
the machine, stamped on every row and RESULTS.md section."""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Optional, Tuple


def command_line() -> str:
    """The command that is running, as someone would retype it from the repository root."""
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(Path.cwd())
    except ValueError:
        pass
    return " ".join(["python", shlex.quote(str(script)), *map(shlex.quote, sys.argv[1:])])


def _repository() -> Path:
    return Path(__file__).resolve().parents[2]  # this file: benchmarks/runner/provenance.py


def _git(*args: str, root: Optional[Path] = None) -> str:
    return subprocess.run(["git", *args], cwd=root or _repository(), capture_output=True, text=True,
                          check=True).stdout.strip()


#: the package's hyperparameters folder, relative to sb3_slil/: its files' named entries (tuned settings) are left
#: out of the package version
HYPERPARAMS = "data/hyperparams"
#: how a named entry's key ends (``Walker2d-v4-tuned``): no env id does, so nothing reads such an entry by env id
#: (``benchmarks/tune.py write`` refuses other names); a block under any other key stays in the version
NAMED_SUFFIX = "-tuned"


def without_named_entries(text: str) -> str:
    """A hyperparameters file's ``text`` less every named entry (a key ending in :data:`NAMED_SUFFIX`) that
    ``sb3_slil.common.zoo_config.write_entry`` appended: the block from its ``# >>> NAME: `` line to its
    ``# <<< NAME`` line, with the blank line above it.  What is left is what a learner reads by env id.  Text with
    no such block comes back as it is; otherwise it ends in one newline, as it did before the first block was
    appended (tests/test_provenance.py checks this against write_entry itself).

    :raises ValueError: a named entry's block whose end line is missing."""
    lines = text.splitlines(keepends=True)
    kept: List[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        key = line[len("# >>> "):].split(": ", 1)[0] if line.startswith("# >>> ") and ": " in line else ""
        if not key.endswith(NAMED_SUFFIX):
            kept.append(line)
            i += 1
            continue
        end = "# <<< " + key
        stop = next((j for j in range(i + 1, len(lines)) if lines[j].rstrip("\n") == end), None)
        if stop is None:
            raise ValueError(f"named entry block {line.strip()!r} has no line {end!r}")
        if kept and not kept[-1].strip():
            kept.pop()
        i = stop + 1
    return text if len(kept) == len(lines) else "".join(kept).rstrip("\n") + "\n"


def _implicit_settings(text: str) -> Optional[str]:
    """:func:`without_named_entries`, or None where nothing but comments is left of a file that had named entries
    (a file of named entries only, as gail.yml and bc.yml are).  Text it cannot read (a cut block, broken YAML)
    comes back whole, so that it counts as it is."""
    import yaml

    try:
        rest = without_named_entries(text)
        if rest == text:
            return text
        return rest if yaml.safe_load(rest) else None
    except (ValueError, yaml.YAMLError):
        return text


def _git_hash(kind: str, body: bytes) -> str:
    return hashlib.sha1(f"{kind} {len(body)}".encode() + b"\0" + body).hexdigest()


def _tree_hash(entries: List[Tuple[str, str, str]]) -> str:
    """Git's object id of a tree of ``(mode, name, id)`` entries (``git ls-tree``'s fields), computed without
    writing it: sorted as git sorts them (a folder's name as ``name/``), modes without leading zeros."""
    def order(entry):
        mode, name, _ = entry
        return name.encode() + (b"/" if mode == "040000" else b"")

    return _git_hash("tree", b"".join(f"{mode.lstrip('0')} {name}".encode() + b"\0" + bytes.fromhex(oid)
                                      for mode, name, oid in sorted(entries, key=order)))


def _ls_tree(tree: str, root: Optional[Path]) -> List[Tuple[str, str, str]]:
    entries = []
    for line in filter(None, _git("ls-tree", "-z", tree, root=root).split("\0")):  # -z: names unquoted
        meta, name = line.split("\t", 1)
        mode, _, oid = meta.split()
        entries.append((mode, name, oid))
    return entries


#: Package versions declared to train and measure exactly what an earlier one does: ``{version: (earlier, why)}``.
#: A listed version is keyed as the earlier one, so that one's cells, rows, caches and checkpoints stay current.
#: Only for a change that reaches no benchmark cell's numbers (a user-facing fix on a path the runner does not
#: take, or takes to the same result), with the reason written here for review; rows still record their commit.
SAME_AS: Dict[str, Tuple[str, str]] = {
    "96438e1": ("bfb95fc", "GAILLearner.save/load keep the return statistics (ret_rms) as well as the "
                           "observations'; the runner already restored both from each checkpoint's "
                           "vecnormalize.npz after loading a GAIL zip, so no cell trains differently"),
    "e28983b": ("bfb95fc", "bfb95fc rewraps a comment's lines in tasks/__init__.py and changes nothing else "
                           "(tests/test_provenance.py checks the diff); the learner ceiling's seed 0 and the "
                           "Reacher4 mixture cells ran at e28983b"),
    "c5e9fad": ("bfb95fc", "adds GAILLearner's disc_grad_penalty, off by default: without it GAILLearner builds "
                           "imitation's GAIL exactly as before (tests/test_gail_penalty.py), and a zip without "
                           "the key loads as 0; the rest moves GPRIL's >= 0 check into common/checks.py "
                           "unchanged (tests/test_provenance.py checks which files changed)"),
    "d786200": ("bfb95fc", "adds GAIL's penalized search space to zoo.py (SEARCH_SAMPLERS), which only "
                           "benchmarks/tune.py --search draws from; no cell builds or trains differently "
                           "(tests/test_provenance.py checks that zoo.py alone changed)"),
    "c287f0a": ("bfb95fc", "adds SLIL's bc_in_ppo_update, True by default, where SLIL trains exactly as before "
                           "(the fused BC term of Eq. 4; tests/test_slil.py); only a cell that sets it False, "
                           "whose id then names it, takes the BC term after PPO's epochs "
                           "(tests/test_provenance.py checks that slil/slil.py alone changed)"),
}


def declared_version(version: str) -> str:
    """The version ``version`` is keyed as: the earliest one :data:`SAME_AS` declares it equal to, or itself."""
    seen = {version}
    while version in SAME_AS:
        version = SAME_AS[version][0]
        if version in seen:
            raise ValueError(f"runner.provenance.SAME_AS: {version} is declared equal to itself through a cycle")
        seen.add(version)
    return version


def package_version(tree: str = "HEAD:sb3_slil", root: Optional[Path] = None) -> str:
    """The version cells and rows are keyed by: the git id (7 digits) of the tree of ``sb3_slil/`` (``tree``: any
    name git resolves to it, an older version's id included), its hyperparameters files taken without their named
    entries, then as :data:`SAME_AS` declares it.  A run reads a named entry only through its overrides, which its
    cell id holds, so writing one (``benchmarks/tune.py write``) leaves every other cell's rows and cache current;
    a file of named entries only counts as absent.  A tree with no named entry keeps its own id; any other change
    to the package, a comment included, is another version unless declared the same."""
    return declared_version(_tree_version(tree, root))


def _tree_version(tree: str, root: Optional[Path]) -> str:
    package = _git("rev-parse", tree, root=root)
    folder = Path(HYPERPARAMS)
    try:
        files = _ls_tree(f"{package}:{folder}", root)
    except subprocess.CalledProcessError:  # a version without the folder
        return package[:7]
    kept, changed = [], False
    for mode, name, oid in files:
        if mode != "040000" and name.endswith(".yml"):
            text = subprocess.run(["git", "cat-file", "blob", oid], cwd=root or _repository(), capture_output=True,
                                  check=True).stdout.decode()
            rest = _implicit_settings(text)
            if rest != text:
                changed = True
                if rest is None:
                    continue
                oid = _git_hash("blob", rest.encode())
        kept.append((mode, name, oid))
    if not changed:
        return package[:7]
    oid = _tree_hash(kept) if kept else None
    while str(folder) != ".":  # rebuild the trees above the changed folder, up to sb3_slil/ itself
        parent = folder.parent
        entries = [e for e in _ls_tree(f"{package}:{parent}" if str(parent) != "." else package, root)
                   if e[1] != folder.name]
        entries += [("040000", folder.name, oid)] if oid else []
        oid = _tree_hash(entries) if entries or str(parent) == "." else None  # git keeps no empty folder
        folder = parent
    return oid[:7]


def renamed_version(version: str, root: Optional[Path] = None) -> str:
    """A version on file (a row's ``package``) as :func:`package_version` names it: where git has no such tree (a
    version computed without named entries, one from another clone's history, ``+dirty``, ``unknown``) the same
    text, or what :data:`SAME_AS` declares it."""
    if not version or "+" in version or not all(c in "0123456789abcdef" for c in version):
        return version
    try:
        return package_version(f"{version}^{{tree}}", root)
    except subprocess.CalledProcessError:
        return declared_version(version)


def _dirty(root: Optional[Path] = None) -> bool:
    """Whether the working tree's ``sb3_slil/`` differs from HEAD's in anything but named entries."""
    root = root or _repository()
    out = subprocess.run(["git", "status", "--porcelain=v1", "-z", "--untracked-files=no", "sb3_slil"], cwd=root,
                         capture_output=True, text=True, check=True).stdout
    records = out.split("\0")
    paths, i = [], 0
    while i < len(records):
        record = records[i]
        i += 1
        if not record:
            continue
        paths.append(record[3:])
        if record[0] in "RC" or record[1] in "RC":  # a rename or copy: its source path is the next record
            paths.append(records[i])
            i += 1
    for path in paths:
        if not (path.startswith(f"sb3_slil/{HYPERPARAMS}/") and path.endswith(".yml")):
            return True
        try:
            shown = subprocess.run(["git", "show", f"HEAD:{path}"], cwd=root, capture_output=True)
            head = _implicit_settings(shown.stdout.decode()) if shown.returncode == 0 else None
            work = _implicit_settings((root / path).read_text()) if (root / path).is_file() else None
        except UnicodeDecodeError:
            return True
        if head != work:
            return True
    return False


@functools.lru_cache(maxsize=None)
def code_version() -> Dict[str, str]:
    """What code a benchmark runs: ``commit`` (HEAD) and ``package`` (:func:`package_version`, which changes only
    when the package does; ``+dirty`` with uncommitted changes there).  A resumable benchmark keys its runs
    by ``package``, so rows made by another version of the package are neither resumed nor mixed in.  Cached:
    the first call, at start-up, names the code that was imported."""
    try:
        commit, package = _git("rev-parse", "--short", "HEAD"), package_version()
        dirty = _dirty()
    except (OSError, subprocess.CalledProcessError, ValueError):  # ValueError: a file git holds is not UTF-8
        return {"commit": "unknown", "package": "unknown"}
    return {"commit": commit, "package": package + ("+dirty" if dirty else "")}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{os.cpu_count()} CPU cores, {cpu}, Python {platform.python_version()}"
