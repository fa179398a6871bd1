"""The sweep runner under faults and bad input: killed workers, a killed runner, cut or damaged results files,
bad flag values.  The cells here train nothing (they return made-up rows at once), so each test takes seconds."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import sweep  # benchmarks/sweep.py: pytest's pythonpath (pyproject.toml) has benchmarks/
from runner import experiments
from runner.cells import Cell

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"

#: pinned, so that a commit made elsewhere during the tests does not start their cells afresh
PACKAGE = {"SB3_SLIL_SWEEP_PACKAGE": "test-package"}


def _run(results, *args):
    """``sweep.main`` in this process (its cache is the test's own, see conftest)."""
    with pytest.MonkeyPatch.context() as patch:
        for key, value in PACKAGE.items():
            patch.setenv(key, value)
        return sweep.main([*args, "--results-dir", str(results), "--no-progress"])


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


# cells of three evaluations (env steps 1, 2, 3: the budget), each run counted in the cell's folder
def _steps_grid():
    return [Cell.make("faults_steps", "CartPole-v1", "none", None, seed, 3) for seed in (0, 1)]


def _steps_run(cell, workdir):
    with open(Path(workdir) / "runs", "a") as handle:
        handle.write("run\n")
    return [{"env_steps": steps, "value": 10 * cell.seed + steps} for steps in (1, 2, 3)]


def _steps_report(rows, results_dir):
    (Path(results_dir) / "report.txt").write_text(" ".join(sorted(r["value"] for r in rows)))


# seed 1 kills its worker on its first attempt only, seed 2 on every attempt
def _killed_grid():
    return [Cell.make("faults_killed", "CartPole-v1", "none", None, seed, 0) for seed in range(3)]


def _killed_run(cell, workdir):
    marker = Path(workdir) / "attempted"
    if cell.seed == 2 or (cell.seed == 1 and not marker.exists()):
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return [{"value": cell.seed}]


# one cell that says where it runs, then takes a minute
def _slow_grid():
    return [Cell.make("faults_slow", "CartPole-v1", "none", None, 0, 0)]


def _slow_run(cell, workdir):
    (Path(os.environ["FAULTS_PIDS"]) / str(os.getpid())).write_text("")
    time.sleep(60)
    return [{"value": 0}]


STEPS = experiments.register(experiments.Experiment("faults_steps", _steps_grid, _steps_run, _steps_report))
experiments.register(experiments.Experiment("faults_killed", _killed_grid, _killed_run))
experiments.register(experiments.Experiment("faults_slow", _slow_grid, _slow_run))


def test_a_killed_worker_fails_its_cell_only_which_is_retried_once(tmp_path, capsys):
    assert _run(tmp_path, "faults_killed", "--workers", "2") == 1  # seed 2 failed in the end
    assert sorted(r["value"] for r in _rows(tmp_path / "faults_killed.csv")) == ["0", "1"]
    failures = _rows(tmp_path / "faults_killed.failures.csv")
    assert sorted((f["seed"], f["attempt"]) for f in failures) == [("1", "1"), ("2", "1"), ("2", "2")]
    assert all(f["error"].startswith("worker lost: BrokenProcessPool") for f in failures)
    assert "1 cell(s) failed" in capsys.readouterr().err


def _alive(pid):
    """Whether ``pid`` runs (a zombie does not: a container's init may never reap it)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_workers_end_when_their_runner_is_killed(tmp_path, signum):
    pids = tmp_path / "pids"
    pids.mkdir()
    # a runner in a process of its own (this module registers its experiments there too)
    driver = "import sys, test_runner_faults, sweep; sys.exit(sweep.main(sys.argv[1:]))"
    path = os.pathsep.join([str(BENCHMARKS), str(Path(__file__).parent)])
    proc = subprocess.Popen([sys.executable, "-c", driver, "faults_slow", "--workers", "1", "--results-dir",
                             str(tmp_path / "results"), "--no-progress"],
                            env={**os.environ, **PACKAGE, "FAULTS_PIDS": str(pids), "PYTHONPATH": path},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    workers = []
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not workers and proc.poll() is None:
            time.sleep(0.05)
            workers = [int(p.name) for p in pids.iterdir()]
        assert workers, "the cell never started"
        proc.send_signal(signum)  # the runner alone, not its process group
        _, err = proc.communicate(timeout=30)
        deadline = time.time() + 10
        while time.time() < deadline and _alive(workers[0]):
            time.sleep(0.1)
        assert not _alive(workers[0]), "the worker outlived its runner"
        if signum == signal.SIGTERM:
            assert proc.returncode == 128 + signum
            assert err.strip().splitlines()[-1].startswith("sweep.py: stopped by SIGTERM")
    finally:
        for pid in [proc.pid, *workers]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        proc.wait()


def test_a_csv_cut_by_whole_rows_runs_again_the_cell_that_lost_them(tmp_path, capsys):
    assert _run(tmp_path, "faults_steps", "--workers", "1") == 0
    path = tmp_path / "faults_steps.csv"
    whole = path.read_bytes()
    lines = whole.splitlines(keepends=True)
    assert len(lines) == 1 + 6
    path.write_bytes(b"".join(lines[:-2]))  # the second cell keeps only its first evaluation
    capsys.readouterr()
    assert _run(tmp_path, "faults_steps", "--dry-run") == 0
    assert [line.split()[0] for line in capsys.readouterr().out.splitlines()[:-1]] == ["done", "pending"]
    assert _run(tmp_path, "faults_steps", "--workers", "1") == 0
    again = path.read_bytes()
    assert again.startswith(b"".join(lines[:-2]))  # the rows on file stay as they were
    assert [(r["seed"], r["env_steps"]) for r in _rows(path)] == [(s, e) for s in "01" for e in "123"]
    [first, second] = (tmp_path / "cache" / "sweeps" / "faults_steps").iterdir()
    assert sorted(len((d / "runs").read_text().split()) for d in (first, second)) == [1, 2]
    assert (tmp_path / "report.txt").read_text() == "1 11 12 13 2 3"


def test_a_line_cut_mid_field_is_set_aside_and_its_cell_run_again(tmp_path, capsys):
    assert _run(tmp_path, "faults_steps", "--workers", "1") == 0
    path = tmp_path / "faults_steps.csv"
    whole = path.read_bytes()
    good = whole[:whole.rindex(b"\n", 0, len(whole) - 1) + 1]
    path.write_bytes(whole[:len(good) + 40])  # the last line cut in the middle, no line end
    capsys.readouterr()
    assert _run(tmp_path, "faults_steps", "--workers", "1") == 0
    err = capsys.readouterr().err.splitlines()
    assert f"sweep.py: {path}:7: cut short (" in err[0] and f"set aside in {path}.damaged" in err[0]
    assert (tmp_path / "faults_steps.csv.damaged").read_bytes() == whole[len(good):len(good) + 40] + b"\r\n"
    assert path.read_bytes().startswith(good)
    assert [(r["seed"], r["env_steps"]) for r in _rows(path)] == [(s, e) for s in "01" for e in "123"]
    assert (tmp_path / "report.txt").read_text() == "1 11 12 13 2 3"


def test_a_damaged_line_inside_the_csv_is_named_in_one_line_and_nothing_is_written(tmp_path, capsys):
    path = tmp_path / "faults_steps.csv"
    cell = _steps_grid()[0]
    text = ('cell_id,package,timesteps,env_steps,note\r\n'
            f'{cell.id},test-package,3,1,"two\r\nlines"\r\n'  # a quoted field: one row, two lines
            f'{cell.id},test-package,3,2\r\n'  # a field short
            f'{cell.id},test-package,3,3,x\r\n')
    path.write_bytes(text.encode())
    for args in (["--report-only"], ["--dry-run"], ["--workers", "1"]):
        assert _run(tmp_path, "faults_steps", *args) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"sweep.py: error: {path}:4: 4 fields where the header has 5; mend or remove that line " \
                      "(nothing was changed)"
        assert path.read_bytes() == text.encode()


@pytest.mark.parametrize("args, expected", [
    (["--workers", "0"], "--workers 0: need at least 1"),
    (["--workers", "-1"], "--workers -1: need at least 1"),
    (["--set", "timesteps=abc"], "--set 'timesteps=abc': timesteps must be a whole number of at least 0"),
    (["--set", "timesteps=-5"], "--set 'timesteps=-5': timesteps must be a whole number of at least 0"),
    (["--set", "timesteps=2.5"], "timesteps must be a whole number"),
    (["--set", "n_demonstrations=0"], "n_demonstrations must be a whole number of at least 1"),
])
def test_bad_flag_values_are_one_line_naming_the_flag(tmp_path, args, expected, capsys):
    # --dry-run: were a value let through, nothing would run
    assert sweep.main(["faults_steps", *args, "--dry-run", "--results-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("sweep.py: error: ") and expected in err
    assert not list(tmp_path.iterdir())


def test_whole_number_flag_values_are_taken():
    assert sweep.main(["faults_steps", "--set", "timesteps=1e3", "--set", "n_demonstrations=all",
                       "--dry-run", "--results-dir", "/nonexistent"]) == 0


def test_a_new_budget_leaves_cells_without_one_as_they_are():
    # BC and the expert's statistics run no env steps (timesteps 0): a --set timesteps that gave them a budget
    # would change only their ids, so they would run again beside their finished rows
    grid = experiments.get("mode_coverage").grid()
    applied = sweep._apply(grid, [("timesteps", 300_000)])
    for before, after in zip(grid, applied, strict=True):
        if before.timesteps == 0:
            assert after.id == before.id
        else:
            assert after.timesteps == 300_000 and after.id != before.id
    assert {c.method for c, a in zip(grid, applied, strict=True) if c.id == a.id} >= {"bc", "expert"}
