"""The sweep runner (benchmarks/sweep.py): rows, resume after a kill, shards, failures, CLI errors, seed rule."""

import csv
import json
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
from runner.dispatch import shard
from runner.seeds import (
    EVAL_OFFSET,
    assert_disjoint,
    evaluation_env_seeds,
    training_env_seeds,
)
from runner.store import VOLATILE_COLUMNS

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"

#: pinned, so that a commit made elsewhere during the tests does not start their cells afresh
PACKAGE = {"SB3_SLIL_SWEEP_PACKAGE": "test-package"}


def _run(results, cache, *args):
    """``sweep.main`` in this process, with its own cache folder."""
    with pytest.MonkeyPatch.context() as patch:
        for key, value in {**PACKAGE, "SB3_SLIL_CACHE": str(cache)}.items():
            patch.setenv(key, value)
        return sweep.main([*args, "--results-dir", str(results), "--no-progress"])


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _content(rows):
    """Rows without the columns that differ between two runs of the same cells (dates, timings, command)."""
    drop = set(VOLATILE_COLUMNS) | {"train_s"}
    return sorted((tuple(sorted((k, v) for k, v in r.items() if k not in drop)) for r in rows))


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    root = tmp_path_factory.mktemp("uninterrupted")
    assert _run(root / "results", root / "cache", "smoke", "--workers", "2") == 0
    return _rows(root / "results" / "smoke.csv")


def test_smoke_through_the_process_pool_gives_curve_rows(uninterrupted):
    grid = experiments.get("smoke").grid()
    assert sorted({r["cell_id"] for r in uninterrupted}) == sorted(c.id for c in grid)
    assert len(uninterrupted) == 2 * len(grid)  # evaluations at 256 and 512 steps
    for row in uninterrupted:
        assert row["package"] == "test-package" and row["machine"] and row["date"] and row["command"]
        assert 0 <= float(row["mean_length"]) <= 500 and row["eval_episodes"] == "3"
        assert int(row["eval_seeds"].split("-")[0]) >= EVAL_OFFSET


def test_killed_sweep_resumes_without_duplicates_and_same_numbers(tmp_path, uninterrupted):
    results, cache = tmp_path / "results", tmp_path / "cache"
    env = {**os.environ, **PACKAGE, "SB3_SLIL_CACHE": str(cache)}
    proc = subprocess.Popen([sys.executable, str(BENCHMARKS / "sweep.py"), "smoke", "--workers", "1",
                             "--results-dir", str(results), "--no-progress"], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    csv_path, deadline = results / "smoke.csv", time.time() + 120
    try:
        # kill the runner and its worker once the first cell is filed and the second has begun
        while time.time() < deadline and proc.poll() is None:
            if csv_path.is_file() and len({r["cell_id"] for r in _rows(csv_path)}) >= 1:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    filed = _rows(csv_path)
    assert len({r["cell_id"] for r in filed}) == 1 and len(filed) == 2
    assert _run(results, cache, "smoke", "--workers", "1") == 0
    resumed = _rows(csv_path)
    assert len(resumed) == len(uninterrupted)  # every cell exactly once
    assert _content(resumed) == _content(uninterrupted)
    assert _run(results, cache, "smoke") == 0 and _rows(csv_path) == resumed  # nothing left to do


def test_cell_terminated_mid_training_resumes_from_its_checkpoint(tmp_path, uninterrupted):
    results, cache = tmp_path / "results", tmp_path / "cache"
    env = {**os.environ, **PACKAGE, "SB3_SLIL_CACHE": str(cache)}
    proc = subprocess.Popen([sys.executable, str(BENCHMARKS / "sweep.py"), "smoke", "--workers", "2",
                             "--results-dir", str(results), "--no-progress"], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    try:
        # SIGTERM as soon as a cell has its first checkpoint (256 of its 512 steps)
        while time.time() < deadline and proc.poll() is None and not list(cache.glob("sweeps/smoke/*/run/latest")):
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep finished before it could be stopped"
        os.killpg(proc.pid, signal.SIGTERM)
    finally:
        proc.wait()
    assert _run(results, cache, "smoke", "--workers", "2") == 0
    assert _content(_rows(results / "smoke.csv")) == _content(uninterrupted)


def test_shards_cover_the_grid_without_overlap(capsys):
    cells = [Cell.make("x", "CartPole-v1", "slil", n, seed, 100) for n in (1, 5, 25) for seed in range(3)]
    first, second = shard(cells, 0, 2), shard(cells, 1, 2)
    assert not set(first) & set(second) and sorted(first + second, key=Cell.key) == sorted(cells, key=Cell.key)
    printed = []
    for part in ("0/2", "1/2"):
        assert sweep.main(["smoke", "--shard", part, "--dry-run", "--results-dir", "/nonexistent"]) == 0
        printed.append({line.split()[-1] for line in capsys.readouterr().out.splitlines()[:-1]})
    assert not printed[0] & printed[1]
    assert printed[0] | printed[1] == {c.id for c in experiments.get("smoke").grid()}


def _grid_with_a_bad_cell():
    return [Cell.make("fails_once", "CartPole-v1", "none", None, seed, 1) for seed in range(3)]


def _run_or_raise(cell, workdir):
    if cell.seed == 1:
        raise ValueError("cell 1 is broken\nsecond line")
    return [{"value": cell.seed}]


def test_a_failing_cell_is_recorded_and_the_others_finish(tmp_path):
    experiments.register(experiments.Experiment("fails_once", _grid_with_a_bad_cell, _run_or_raise))
    status = _run(tmp_path, tmp_path / "cache", "fails_once", "--workers", "2")
    assert status == 1  # one failed cell
    rows, failures = _rows(tmp_path / "fails_once.csv"), _rows(tmp_path / "fails_once.failures.csv")
    assert sorted(r["value"] for r in rows) == ["0", "2"]
    assert [f["error"] for f in failures] == ["ValueError: cell 1 is broken"]
    assert "cell 1 is broken" in Path(failures[0]["log"]).read_text()  # the traceback is in the cell's log


@pytest.mark.parametrize("args, expected", [
    (["nope"], "unknown experiment 'nope'; known experiments: "),
    (["smoke", "--set", "lambda_gate"], "expected KEY=VALUE"),
    (["smoke", "--set", "lamda_gate=3"], "SLIL takes no argument 'lamda_gate'"),
    (["smoke", "--shard", "2/2"], "need 0 <= I < N"),
])
def test_bad_input_is_one_line(args, expected, capsys):
    assert sweep.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err
    if args == ["nope"]:
        assert "smoke" in err


def test_evaluation_seeds_never_overlap_training_seeds():
    train = {s for seed in (0, 1, 7, 999) for chunk in range(0, 3000, 7) for n_envs in (1, 8, 64)
             for s in training_env_seeds(seed, chunk, n_envs)}
    evaluation = {s for seed in (0, 1, 7, 999) for s in evaluation_env_seeds(seed, 1000)}
    assert not train & evaluation and max(train) < EVAL_OFFSET <= min(evaluation)
    assert_disjoint(train, evaluation)
    with pytest.raises(AssertionError):
        assert_disjoint([EVAL_OFFSET + 3], [EVAL_OFFSET + 3])
    with pytest.raises(ValueError):
        training_env_seeds(1000, 0, 1)


def test_cell_ids_are_stable_and_readable():
    cell = Cell.make("e", "sb3_slil/Reacher4-v0", "bc_only", 4, 2, 1000, {"lambda_gate": 3})
    again = Cell.make("e", "sb3_slil/Reacher4-v0", "bc_only", 4, 2, 1000, {"lambda_gate": 3})
    assert cell == again and cell.id == again.id and hash(cell) == hash(again)
    assert cell.id.startswith("sb3-slil-Reacher4-v0_bc-only_n4_s2_t1000_lambda-gate=3_")
    assert cell.id != Cell.make("f", "sb3_slil/Reacher4-v0", "bc_only", 4, 2, 1000, {"lambda_gate": 3}).id
    with pytest.raises(ValueError, match="not JSON"):
        Cell.make("e", "CartPole-v1", "slil", None, 0, 1, {"x": object()})


def test_smoke_through_a_local_ray_instance_gives_the_same_rows(tmp_path, uninterrupted):
    pytest.importorskip("ray")
    assert _run(tmp_path / "results", tmp_path / "cache", "smoke", "--backend", "ray", "--workers", "2") == 0
    assert _content(_rows(tmp_path / "results" / "smoke.csv")) == _content(uninterrupted)


def test_slil_cells_read_slil_yml_as_rl_zoo_does_normalize_included():
    """Every SLIL-family cell is make_learner("slil") with its learner's kwargs: the ablation's "slil" is the
    comparison's, both built from slil.yml as RL-Zoo reads it."""
    from runner.train import learner_of
    from sb3_slil.baselines import env_settings
    from sb3_slil.baselines.common import ppo_settings
    from sb3_slil.common.zoo_config import slil_config, slil_hyperparams_file
    from sb3_slil.zoo import HYPERPARAMS

    assert slil_hyperparams_file() == HYPERPARAMS
    hopper = slil_config("Hopper-v4")
    assert hopper.normalize_kwargs == {"norm_obs": True, "norm_reward": False, "gamma": 0.99}
    assert "normalize" not in hopper.algo_kwargs and "n_envs" not in hopper.algo_kwargs
    assert slil_config("CartPole-v1").normalize_kwargs is None and slil_config("CartPole-v1").n_envs == 8
    ablation = Cell.make("ablation", "Hopper-v4", "density_only", 4, 0, 10, {"lambda_gate": 3, "n_envs": 2})
    method, kwargs = learner_of(ablation)
    assert (method, kwargs) == ("slil", {"bc_coef": 0.0, "lambda_gate": 3, "n_envs": 2})
    assert learner_of(Cell.make("comparison", "Hopper-v4", "slil", 4, 0, 10)) == learner_of(
        Cell.make("ablation", "Hopper-v4", "slil", 4, 0, 10))
    assert env_settings(method, "Hopper-v4", **kwargs) == (2, hopper.normalize_kwargs)
    settings, _, _ = ppo_settings("Hopper-v4", kwargs, keep_slil_keys=True)
    assert settings["lambda_gate"] == 3 and settings["bc_coef"] == 0.0 and settings["n_steps"] == 512


def _copy_rows_from_before_the_runner(name, folder):
    """The results CSV's rows that no runner cell made (no ``cell_id``), as a CSV in ``folder``: tests of how
    the old rows are kept must not depend on which runner rows a session has added since."""
    source = BENCHMARKS / "results" / f"{name}.csv"
    with open(source, newline="") as handle:
        reader = csv.DictReader(handle)
        fields, rows = reader.fieldnames, [r for r in reader if not r.get("cell_id")]
    with open(folder / f"{name}.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def test_first_result_report_keeps_the_rows_from_before_the_runner(tmp_path):

    _copy_rows_from_before_the_runner("first_result", tmp_path)
    assert sweep.main(["first_result", "--report-only", "--results-dir", str(tmp_path)]) == 0
    section = (tmp_path / "RESULTS.md").read_text()
    assert "| Walker2d-v4 | BC | 0, 1, 2 | – | 0.75 ± 0.10 |" in section
    assert (tmp_path / "first_result.png").is_file()
    from runner.store import ResultStore

    assert ResultStore(tmp_path, "first_result").done_ids(None) == set()  # old rows are kept, never "done"


def test_every_ablation_name_is_a_runner_method():
    """The ablation experiment names its learners by sb3_slil.slil.ABLATIONS; the runner must resolve each."""
    from runner.train import learner_of
    from sb3_slil.slil import ABLATIONS

    for name, kwargs in ABLATIONS.items():
        assert learner_of(Cell.make("ablation", "Hopper-v4", name, 4, 0, 10)) == ("slil", kwargs)
    assert learner_of(Cell.make("comparison", "Hopper-v4", "bc", 4, 0, 0)) == ("bc", {})
    with pytest.raises(ValueError, match="unknown method 'bogus'; known: bc, bc_only, density_only, dril"):
        learner_of(Cell.make("ablation", "Hopper-v4", "bogus", 4, 0, 10))


def test_density_and_pretrained_flows_grids_and_cell_ids_are_stable():
    from sb3_slil.flows import VARIANTS
    from sb3_slil.tasks import TASK_IDS

    density = experiments.get("density").grid()
    assert len(density) == 2 * 4 * 3 * 5 and len({c.id for c in density}) == len(density)
    assert {c.method for c in density} == set(VARIANTS)
    assert {c.task for c in density} == {"Hopper-v4", "Walker2d-v4"}
    # the first grid's cells keep their ids and order; the reference configurations' cells follow them
    assert {c.method for c in density[:72]} == {"dcnf", "cnf", "softflow"}
    assert density[0].id == "Hopper-v4_dcnf_n4_s0_t0_iterations=2000_5361c6dd"
    assert density[71].id == "Walker2d-v4_softflow_n25_s2_t0_iterations=2000_60befdd7"
    assert {c.method for c in density[72:]} == {"cnf_ffjord", "softflow_ref"}
    flows = experiments.get("pretrained_flows").grid()
    assert [c.task for c in flows] == TASK_IDS and {c.n_demonstrations for c in flows} == {None}
    assert flows[0].id == "CartPole-v1_dcnf_nall_s0_t0_iterations=2000_307ad07e"
    assert experiments.get("density").work(density[0]) == 2000  # --dry-run counts flow iterations


@pytest.mark.parametrize("args, expected", [
    (["density", "--set", "hiden_dims=[8]"], "a flow cell takes no argument 'hiden_dims'"),
    (["pretrained_flows", "--set", "install=yes"], "install must be false, true or \"overwrite\""),
    (["density", "--only", "task=Hopper"], "no cell left; task values here: Hopper-v4, Walker2d-v4"),
    (["density", "--only", "colour=red"], "FIELD one of task, method, variant, n_demonstrations, seed"),
])
def test_flow_experiments_refuse_bad_input_in_one_line(args, expected, capsys):
    assert sweep.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err


def _copy_test_demonstrations(cache):
    """The held-out trajectories this machine has regenerated already (else a cell regenerates them)."""
    import shutil

    from sb3_slil.common.paths import cache_dir

    if (cache_dir() / "demonstrations").is_dir():
        shutil.copytree(cache_dir() / "demonstrations", cache / "demonstrations")


TINY_FLOW = ["--set", "iterations=3", "--set", "hidden_dims=[8]", "--set", "batch_size=64", "--set", "n_test=2",
             "--set", "emd_points=100", "--set", "marginal_points=200"]


def test_tiny_density_cell_runs_and_its_report_keeps_the_old_rows(tmp_path):

    from sb3_slil.metrics import FLOW_METRICS

    _copy_test_demonstrations(tmp_path / "cache")
    _copy_rows_from_before_the_runner("density", tmp_path)
    old = _rows(tmp_path / "density.csv")
    one = ["--only", "task=Hopper-v4", "--only", "method=dcnf", "--only", "n_demonstrations=4", "--only", "seed=0"]
    assert _run(tmp_path, tmp_path / "cache", "density", *one, *TINY_FLOW, "--workers", "1") == 0
    rows = _rows(tmp_path / "density.csv")
    assert rows[:len(old)] == [{**r, **{k: "" for k in rows[0] if k not in r}} for r in old]  # kept as they were
    (new,) = rows[len(old):]
    assert new["task"] == "Hopper-v4" and new["package"] == "test-package" and new["iterations_run"] == "3"
    for key in (*FLOW_METRICS, "test_states", "emd_points", "marginal_points"):
        assert new[key] not in ("", None), key
    assert new["emd_points"] == "100" and new["hidden_dims"] == "8" and new["test_trajectories"] == "2"
    section = (tmp_path / "RESULTS.md").read_text()
    assert "### Series 1: before the runner, 1000 iterations, state-wise validation" in section
    assert "| Hopper-v4 | DCNF | -0.98 ± 0.51 | 4.68 ± 0.18 | 4.90 ± 0.10 | 4.98 ± 0.19 |" in section
    assert "### Series 2: package `test-package`, 3 iterations, trajectory-wise validation" in section
    assert (tmp_path / "density_fig9.png").is_file()
    # a rerun finds the cell done (nothing run, nothing added)
    assert _run(tmp_path, tmp_path / "cache", "density", *one, *TINY_FLOW, "--report-only") == 0
    assert len(_rows(tmp_path / "density.csv")) == len(old) + 1


def test_pretrained_flows_report_keeps_the_rows_from_before_the_runner(tmp_path):

    _copy_rows_from_before_the_runner("pretrained_flows", tmp_path)
    assert sweep.main(["pretrained_flows", "--report-only", "--results-dir", str(tmp_path)]) == 0
    section = (tmp_path / "RESULTS.md").read_text()
    hopper = "| Hopper-v4 | bundled when made | 11 | 15315 | 2000 | 129.7 | 8.069 | 7.612 | 2.236 | 2.061 | 0.101"
    assert hopper in section
    assert "| Humanoid-v4 | bundled when made | 376 | 4304 | 2000 | 494.2 |" in section
    from runner.store import ResultStore

    assert ResultStore(tmp_path, "pretrained_flows").done_ids(None) == set()


def test_pretrained_flow_cell_installs_only_when_asked_and_never_over_another_silently(tmp_path, monkeypatch):
    import sb3_slil.flows.pretrained as pretrained
    from runner.experiments import pretrained_flows

    bundled = tmp_path / "data" / "CartPole-v1-dcnf.zip"
    monkeypatch.setattr(pretrained, "pretrained_path", lambda env_id, n=None: bundled)
    tiny = {"iterations": 2, "n_test": 2, "emd_points": 50, "marginal_points": 100}

    def cell(install):
        return Cell.make("pretrained_flows", "CartPole-v1", "dcnf", None, 0, 0, {**tiny, "install": install})

    (row,) = pretrained_flows.run(cell(False), tmp_path / "a")
    assert row["installed"] == "" and not bundled.exists() and row["iterations_run"] == 2
    (row,) = pretrained_flows.run(cell(True), tmp_path / "b")
    assert row["installed"] == str(bundled) and bundled.read_bytes() == (tmp_path / "b" / "flow.zip").read_bytes()
    assert pretrained_flows.run(cell(True), tmp_path / "b")[0]["flow_sha256"] == row["flow_sha256"]  # resumed
    bundled.write_bytes(b"another flow")
    with pytest.raises(FileExistsError, match="install=true only adds a missing bundled flow"):
        pretrained_flows.run(cell(True), tmp_path / "c")
    assert not (tmp_path / "c" / "flow.zip").exists() and bundled.read_bytes() == b"another flow"  # refused first
    pretrained_flows.run(cell("overwrite"), tmp_path / "b")
    assert bundled.read_bytes() == (tmp_path / "b" / "flow.zip").read_bytes()


def test_reward_search_names_old_and_new_rows_by_what_they_ran():
    """The old script's rows (no cell id) are named by what their package ran; runner rows by their cell."""
    from runner.experiments import reward_search

    old = {"variant": "density_soft", "package": "2afbd82", "flow": "default"}
    assert reward_search.variant_of(old) == "density_soft_floor10"
    assert reward_search.variant_of({**old, "package": "cd924e8", "variant": "density_soft_floor3"}) == \
        "density_soft"
    cell = next(c for c in reward_search.grid() if c.method == "density_only" and c.kwargs == {"reward": "raw"})
    row = {"cell_id": cell.id, "method": cell.method, "overrides": json.dumps(cell.kwargs)}
    assert reward_search.variant_of(row) == "density_raw"
    assert len({c.id for c in reward_search.grid()}) == len(reward_search.grid())


def test_expert_table_grid_has_one_stable_cell_per_bundled_expert():
    from sb3_slil.experts.storage import MANIFEST, expert_dir
    from sb3_slil.tasks import TASK_IDS

    cells = experiments.get("expert_table").grid()
    assert [c.task for c in cells] == [t for t in TASK_IDS if (expert_dir(t) / MANIFEST).is_file()]
    assert {(c.method, c.timesteps, c.seed, c.n_demonstrations) for c in cells} == {("expert", 0, 1000, None)}
    assert [c.id for c in cells] == [c.id for c in experiments.get("expert_table").grid()]
    assert len({c.id for c in cells}) == len(cells)
    assert cells[0].id == "CartPole-v1_expert_nall_s1000_t0_episodes=50_93f00a09"


OLD_EXPERT_COLUMNS = ("env_id", "algo", "train_steps_per_mode", "n_modes", "episodes", "seed", "expert_mean",
                      "expert_std", "expert_length", "random_mean", "random_std", "random_length",
                      "mode_frequencies", "zoo_trpo")


def test_tiny_expert_table_cell_runs_keeps_old_rows_and_leaves_the_bundled_stats_alone(tmp_path):

    from sb3_slil.experts.evaluation import stats_path

    bundled = stats_path("CartPole-v1").read_bytes()
    _copy_rows_from_before_the_runner("expert_table", tmp_path)
    old = _rows(tmp_path / "expert_table.csv")
    assert _run(tmp_path, tmp_path / "cache", "expert_table", "--only", "task=CartPole-v1", "--set", "episodes=2",
                "--workers", "1") == 0
    rows = _rows(tmp_path / "expert_table.csv")
    assert rows[:len(old)] == [{**r, **{k: "" for k in rows[0] if k not in r}} for r in old]  # kept as they were
    (new,) = rows[len(old):]
    assert all(new[k] != "" for k in OLD_EXPERT_COLUMNS if k != "mode_frequencies"), new
    assert new["env_id"] == "CartPole-v1" and new["episodes"] == "2" and new["seed"] == "1000"
    assert float(new["expert_mean"]) > 400 and new["installed"] == "" and new["expert_final_distance_mean"] == ""
    assert stats_path("CartPole-v1").read_bytes() == bundled  # no install, no write
    section = (tmp_path / "RESULTS.md").read_text()
    assert ("| sb3_slil/Reacher4-v0 | -3.0 ± 0.9 | TRPO | -37.7 ± 3.5 | 50 | — | 0.26 0.26 0.26 0.22 | — | "
            "200,000 | — | — |") in section  # an old row, shown
    assert "| CartPole-v1 | 500.0 ± 0.0 |" in section and "| 100,000 | — | — |" in section  # the new row wins


def test_expert_table_report_only_keeps_the_rows_from_before_the_runner(tmp_path):
    _copy_rows_from_before_the_runner("expert_table", tmp_path)
    assert sweep.main(["expert_table", "--report-only", "--results-dir", str(tmp_path)]) == 0
    section = (tmp_path / "RESULTS.md").read_text()
    assert "| Hopper-v4 | 2826.6 ± 946.4 | TRPO | 16.1 ± 11.2 | 705 | — | — | 3618.4 | 1,000,000 | — | — |" \
        in section
    assert "50 fresh episodes each (seeds from 1000)" in section
    from runner.store import ResultStore

    assert ResultStore(tmp_path, "expert_table").done_ids(None) == set()


def test_expert_table_reacher_cell_measures_final_distances_and_installs_only_when_asked(tmp_path, monkeypatch):
    import sb3_slil.experts.evaluation as evaluation
    from runner.experiments import expert_table

    saved = []
    bundled = evaluation.stats_path("sb3_slil/Reacher1-v0").read_bytes()
    monkeypatch.setattr(evaluation, "save_stats", lambda stats, path=None: saved.append(stats))

    def cell(**extra):
        return Cell.make("expert_table", "sb3_slil/Reacher1-v0", "expert", None, 1000, 0, {"episodes": 2, **extra})

    (row,) = expert_table.run(cell(), tmp_path / "a")
    assert saved == [] and row["installed"] == ""
    median, mean, near = (float(row[k]) for k in expert_table.DISTANCE_COLUMNS)
    assert 0 <= median < 0.1 and 0 <= mean < 0.1 and near in (0.0, 0.5, 1.0)
    assert row["expert_mean"] > -10 and row["episodes"] == 2
    expert_table.report([{k: str(v) for k, v in row.items()}], tmp_path)  # the new columns, in cm
    lines = (tmp_path / "RESULTS.md").read_text().splitlines()
    line = next(x for x in lines if x.startswith("| sb3_slil/Reacher1"))
    [mode_median] = [float(d) for d in row["mode_final_distance_median"].split()]  # Reacher1: one mode
    assert 0 <= mode_median < 0.1
    assert line.endswith(f"| {100 * median:.2f} / {100 * mean:.2f} | {near:.2f} | {100 * mode_median:.1f} |"), line
    (row,) = expert_table.run(cell(install=True), tmp_path / "b")
    assert row["installed"] == str(evaluation.stats_path("sb3_slil/Reacher1-v0"))
    assert [s["expert"]["episodes"] for s in saved] == [2]  # the measurement, through save_stats
    assert evaluation.stats_path("sb3_slil/Reacher1-v0").read_bytes() == bundled


def test_expert_table_refuses_an_install_value_that_is_not_true_or_false(capsys):
    assert sweep.main(["expert_table", "--set", "install=yes"]) == 2
    assert "install must be true or false" in capsys.readouterr().err


def test_a_reward_override_with_an_unknown_mode_is_refused_before_any_cell_runs():
    from runner.train import check_slil_override

    with pytest.raises(ValueError, match="reward must be one of 'soft', 'calibrated', 'raw', got 'bogus'"):
        check_slil_override("reward", "bogus")
    check_slil_override("reward", "raw")


def _tiny_learner_cell(method, timesteps):
    import importlib.util

    spec = importlib.util.spec_from_file_location("baseline_settings", Path(__file__).parent / "test_baselines.py")
    tiny = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tiny)
    return Cell.make("comparison", "CartPole-v1", method, 2, 0, timesteps, tiny.TINY[method])


@pytest.mark.parametrize("method", ["gail", "dril", "kde", "pwil_ppo"])
def test_baseline_cells_resume_from_their_checkpoint_as_if_never_stopped(tmp_path, method):
    from runner.train import train_learner_cell

    straight = train_learner_cell(_tiny_learner_cell(method, 256), tmp_path / "straight", 128, 2)
    # a run stopped after its first evaluation, then started again in the same folder with the full budget
    first = train_learner_cell(_tiny_learner_cell(method, 128), tmp_path / "stopped", 128, 2)
    resumed = train_learner_cell(_tiny_learner_cell(method, 256), tmp_path / "stopped", 128, 2)
    assert [r["env_steps"] for r in straight] == [128, 256] and len(first) == 1
    assert resumed[0] == first[0]  # the first evaluation is read back, not redone
    drop = {"train_s"}
    assert [{k: v for k, v in r.items() if k not in drop} for r in resumed] == \
        [{k: v for k, v in r.items() if k not in drop} for r in straight]


@pytest.mark.parametrize("method, task, transitions", [("pwil", "sb3_slil/Reacher1-v0", 200 + 256),
                                                       ("gpril", "CartPole-v1", 256)])
def test_a_cell_with_a_replay_buffer_keeps_it_from_chunk_to_chunk(tmp_path, method, task, transitions):
    """Each chunk reopens its learner from the checkpoint: PWIL's SAC (200 prefilled expert transitions) and
    GPRIL must go on with every transition of the 2 chunks of 128 env steps, not with a fresh buffer each chunk."""
    import importlib.util

    from runner.train import last_checkpoint, reopen_learner, train_learner_cell

    spec = importlib.util.spec_from_file_location("baseline_settings", Path(__file__).parent / "test_baselines.py")
    tiny = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tiny)
    cell = Cell.make("comparison", task, method, 2, 0, 256, tiny.TINY[method])
    assert [r["env_steps"] for r in train_learner_cell(cell, tmp_path, 128, 2)] == [128, 256]
    learner = reopen_learner(cell, last_checkpoint(tmp_path), seed=0)  # as the next chunk, or an experiment
    buffer = learner.replay_buffer if method == "pwil" else learner.replay
    assert (buffer.size() if method == "pwil" else len(buffer)) == transitions


def test_comparison_grid_runs_every_method_of_the_interface_and_bc_once():
    from sb3_slil.baselines import METHODS

    grid = experiments.get("comparison").grid()
    assert {c.method for c in grid} == set(METHODS)
    assert all(c.timesteps == 0 for c in grid if c.method == "bc")
    assert len(grid) == len(METHODS) * 2 * 3 and len({c.id for c in grid}) == len(grid)


def test_zoo_defaults_cell_trains_through_rl_zoo_and_evaluates_what_it_saved(tmp_path):
    from runner.experiments import zoo_defaults

    cell = Cell.make("zoo_defaults", "CartPole-v1", "slil", None, 0, 256, {"n_timesteps": 256})
    [row] = zoo_defaults.run(cell, tmp_path)
    assert "rl_zoo3.train --algo slil --env CartPole-v1" in row["zoo_command"] and "-n 256" in row["zoo_command"]
    assert 256 <= row["env_steps"] < 1024 and row["eval_episodes"] == zoo_defaults.N_EVAL
    assert int(row["eval_seeds"].split("-")[0]) >= EVAL_OFFSET
    assert list(tmp_path.glob("zoo/slil/*/CartPole-v1.zip"))
    with pytest.raises(ValueError, match="only override is n_timesteps"):
        zoo_defaults.check_override("bc_coef", 0.5)


def test_gail_check_discriminator_shares_follow_its_logits_and_the_report_names_variants(tmp_path):
    import torch

    from runner.experiments import gail_check
    from sb3_slil.baselines import make_learner
    from sb3_slil.experts import load_demonstrations

    assert [gail_check.variant_of(c.n_demonstrations, c.kwargs, c.timesteps) for c in gail_check.grid()] == list(
        gail_check.VARIANTS)
    learner = make_learner("gail", "sb3_slil/Reacher1-v0", n_demonstrations=2, device="cpu", n_envs=1, n_steps=64,
                           batch_size=64, n_epochs=1, demo_batch_size=64, policy_kwargs={"net_arch": [8]})
    demos = load_demonstrations("sb3_slil/Reacher1-v0", n=2)
    mine = gail_check.policy_trajectories(learner, "sb3_slil/Reacher1-v0", [5, 6])
    assert [len(t.acts) for t in mine] == [50, 50]
    share = gail_check.accepted_share(learner, demos)
    assert 0.0 <= share <= 1.0
    last = [m for m in learner.reward_net.modules() if isinstance(m, torch.nn.Linear)][-1]
    for bias, expected in ((1e6, 1.0), (-1e6, 0.0)):  # logit > 0 is "expert": a huge bias decides every one
        with torch.no_grad():
            last.bias.fill_(bias)
        assert gail_check.accepted_share(learner, demos + mine) == expected
    common = {"cell_id": "c1", "package": "p", "n_demonstrations": "4", "mean_length": "200",
              "timesteps": "200000"}
    rows = [dict(common, env_steps=str(s), scaled_return=str(v), overrides="{}")
            for s, v in ((50_000, .1), (99_840, .9), (100_352, .2))]  # 99,840: a near-duplicate, left out
    rows[-1].update(dict(zip(gail_check.DISC_COLUMNS, ("0.99", "0.1", "0.0"), strict=True)))
    rows.append(dict(common, cell_id="c2", env_steps="1", scaled_return="0.5", n_demonstrations="4",
                     overrides='{"n_disc_updates_per_round": 1}'))
    gail_check.report(rows, tmp_path)
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| n4 | `p` | 100,352 | 0.15 | 200 | 0.99 | 0.10 | 0.00 |" in text
    assert "| n4_1update | `p` | 1 | 0.50 | 200 | — | — | — |" in text


def test_pwil_check_scores_an_episode_as_the_reward_wrapper_paid_it_and_the_report_names_variants(tmp_path):
    import numpy as np
    from imitation.data.types import Trajectory

    from runner.experiments import pwil_check
    from sb3_slil.baselines import make_learner
    from sb3_slil.experts import load_demonstrations

    assert [pwil_check.variant_of(c.method, c.kwargs, c.timesteps) for c in pwil_check.grid()] == list(
        pwil_check.VARIANTS)
    learner = make_learner("pwil_ppo", "sb3_slil/Reacher1-v0", n_demonstrations=2, device="cpu", n_envs=1,
                           n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [8]})
    wrapper = learner.reward_wrapper
    # one episode of random actions through the wrapper, as training steps it: what it paid each step
    wrapper.seed(3)
    obs, states, actions, paid, done = wrapper.reset(), [], [], [], False
    rng = np.random.default_rng(0)
    while not done:
        action = rng.uniform(-1, 1, size=(1, 2)).astype(np.float32)
        states.append(obs[0])
        actions.append(action[0])
        obs, reward, dones, _ = wrapper.step(action)
        paid.append(reward[0])
        done = bool(dones[0])
    episode = Trajectory(np.array(states + [states[-1]]), np.array(actions), None, terminal=True)
    np.testing.assert_allclose(wrapper.episode_rewards(episode), paid, rtol=1e-6)
    demos = load_demonstrations("sb3_slil/Reacher1-v0", n=2)
    assert pwil_check.mean_step_reward(wrapper, demos) > 5 * pwil_check.mean_step_reward(wrapper, [episode])
    common = {"cell_id": "c1", "package": "p", "method": "pwil_ppo", "mean_length": "300", "timesteps": "200000"}
    rows = [dict(common, env_steps=str(s), scaled_return=str(v), overrides="{}")
            for s, v in ((100_352, .1), (150_016, .2), (200_192, .3))]
    rows[-1].update(dict(zip(pwil_check.REWARD_COLUMNS, ("2.4", "2.0", "0.1"), strict=True)))
    rows.append(dict(common, cell_id="c2", method="pwil", env_steps="1", scaled_return="0.5", timesteps="100000",
                     overrides='{"expert_transitions": 0}'))
    pwil_check.report(rows, tmp_path)
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| ppo | `p` | 200,192 | 0.20 | 0.10 0.20 0.30 | 300 | 2.40 | 2.00 | 0.10 |" in text
    assert "| sac_no_prefill | `p` | 1 | 0.50 | 0.50 | 300 | — | — | — |" in text


def test_tail_means_leave_out_a_near_duplicate_last_evaluation():
    from runner.reporting import tail_means

    steps = [400_000, 450_000, 499_712, 500_224]
    rows = [{"task": "T", "n_demonstrations": "4", "method": "gail", "package": "p", "seed": "0",
             "env_steps": str(s), "scaled_return": str(v), "mean_length": "1"} for s, v in zip(steps, (1, 2, 9, 3),
                                                                                               strict=True)]
    [[plain]] = tail_means(rows, 3).values()
    [[spaced]] = tail_means(rows, 3, min_gap=25_000).values()
    assert plain["scaled_return"] == pytest.approx((2 + 9 + 3) / 3)
    assert spaced["scaled_return"] == pytest.approx((1 + 2 + 3) / 3) and spaced["env_steps"] == 500_224


def test_comparison_draws_a_method_at_its_newest_package_and_marks_its_older_cells(tmp_path):
    """Cells of a method's older code stay in the CSV; averaged or overwritten into one curve with its current
    cells (same seed, same env steps) they drew a mixture."""
    from runner.experiments import comparison
    from runner.reporting import newest_packages, seed_curves

    def row(package, date, steps, value):
        return {"task": "Walker2d-v4", "n_demonstrations": "4", "method": "gpril", "package": package, "seed": "0",
                "date": date, "env_steps": str(steps), "scaled_return": str(value), "mean_length": "100"}

    steps = (400_000, 450_000, 500_000)
    new = [row("new", "2026-12-17T10:00:00", s, 0.7) for s in steps]
    old = [row("old", "2026-12-16T10:00:00", s, 0.1) for s in steps]
    assert newest_packages(new + old) == newest_packages(old + new) == {("Walker2d-v4", "4", "gpril"): "new"}
    assert seed_curves(new + old, "Walker2d-v4", "4", "gpril", "new") == {"0": dict.fromkeys(steps, 0.7)}
    comparison.report(new + old, tmp_path)
    table = [line for line in (tmp_path / "RESULTS.md").read_text().splitlines() if line.startswith("| Walker")]
    assert table == ["| Walker2d-v4 | gpril | `new` | 0 | 500,000 | 0.70 | 100 |",
                     "| Walker2d-v4 | gpril | `old` (older code) | 0 | 500,000 | 0.10 | 100 |"]


def test_a_single_seed_cell_is_written_without_a_std():
    """One seed's '0.79 ± 0.00' read as a measured spread of zero; it is written bare, several seeds with ±."""
    from runner.reporting import mean_std

    assert mean_std([0.785]) == "0.79"
    assert mean_std([0.75, 0.85]) == "0.80 ± 0.05"
    assert mean_std([]) == mean_std([float("nan")]) == "—"
    assert mean_std([1.23456, 1.23456], digits=3) == "1.235 ± 0.000"


def test_gpril_check_measures_the_policy_on_expert_pairs_and_the_report_names_variants(tmp_path):
    import numpy as np
    import torch

    from runner.experiments import gpril_check
    from sb3_slil.baselines import make_learner
    from sb3_slil.experts import load_demonstrations

    cells = [(gpril_check.variant_of(c.kwargs), c.seed) for c in gpril_check.grid()]
    assert cells == [(name, 0) for name in gpril_check.VARIANTS] + [
        (name, seed) for seed in (1, 2) for name in ("beta_d_0.1", "beta_d_0")]
    assert gpril_check.variant_of({}) == "beta_d_1"  # rows from before the default became 0.1
    learner = make_learner("gpril", "sb3_slil/Reacher1-v0", n_demonstrations=2, device="cpu")
    demos = load_demonstrations("sb3_slil/Reacher1-v0", n=2)
    with torch.no_grad():
        learner.policy.log_std.fill_(-1.5)
    fit = gpril_check.expert_fit(learner, demos)
    assert fit["heldout_log_std"] == pytest.approx(-1.5, abs=1e-4)
    obs = torch.as_tensor(np.concatenate([t.obs[:-1] for t in demos]), dtype=torch.float32)
    acts = torch.as_tensor(np.concatenate([t.acts for t in demos]), dtype=torch.float32)
    with torch.no_grad():
        _, log_prob, _ = learner.policy.evaluate_actions(obs, acts)
    assert fit["heldout_expert_nll"] == pytest.approx(-log_prob.mean().item(), abs=1e-3)
    common = {"cell_id": "c1", "package": "p", "mean_length": "150", "timesteps": "200000", "seed": "0"}
    rows = [dict(common, env_steps=str(s), scaled_return=str(v), overrides="{}")
            for s, v in ((150_016, .1), (175_104, .2), (200_192, .3))]
    rows[-1].update(dict(zip(gpril_check.POLICY_COLUMNS, ("-3.3", "-1.2"), strict=True)))
    rows.append(dict(common, cell_id="c2", env_steps="1", scaled_return="0.5", overrides='{"beta_d": 0.0}'))
    gpril_check.report(rows, tmp_path)
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| beta_d_1, seed 0 | `p` | 200,192 | 0.20 | 0.10 0.20 0.30 | 150 | -3.30 | -1.20 |" in text
    assert "| beta_d_0, seed 0 | `p` | 1 | 0.50 | 0.50 | 150 | — | — |" in text
    assert "seed by seed" not in text  # no seed has both contenders yet
    # the contenders seed by seed; seed 1's β_d = 0.1 ran twice and the newer cell counts
    contender = {"0.1": '{"beta_d": 0.1}', "0": '{"beta_d": 0.0}'}
    for cell_id, seed, beta, value, date in (("a", "0", "0.1", .6, "1"), ("b", "1", "0.1", .9, "1"),
                                             ("b", "1", "0.1", .8, "2"), ("d", "1", "0", .5, "1")):
        rows.append(dict(common, cell_id=cell_id, package=f"p{date}", seed=seed, env_steps="200000",
                         scaled_return=str(value), overrides=contender[beta], date=date))
    gpril_check.report(rows, tmp_path)
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| 0 | 0.60 | 0.50 | +0.10 |" in text and "| 1 | 0.80 | 0.50 | +0.30 |" in text
    assert "| mean ± std | 0.70 ± 0.10 | 0.50 ± 0.00 | 0.20 ± 0.10 |" in text


def test_a_flow_cell_killed_in_its_fit_resumes_the_fit(tmp_path, kill_at):
    import numpy as np

    from runner.flow_cells import FIT_CHECKPOINT, fitted_flow
    from sb3_slil.flows import DCNF

    states = np.random.default_rng(0).normal(size=(200, 2)).astype(np.float32)
    logger = kill_at(10)

    def fit(checkpoint_path):
        flow = DCNF(2, hidden_dims=(8,), device="cpu").fit(states, n_iterations=15, eval_every=5, logger=logger,
                                                           progress_bar=False, checkpoint_path=checkpoint_path)
        return flow, {"train_states": len(states)}

    with pytest.raises(KeyboardInterrupt):
        fitted_flow(tmp_path, fit)
    assert (tmp_path / FIT_CHECKPOINT).is_file()
    logger.at = None
    flow, info = fitted_flow(tmp_path, fit)
    assert info["fit_resumed_at"] == 5 and flow.training_summary["iterations"] == 15
    assert info["train_wall_s"] >= flow.training_summary["earlier_attempts_s"] > 0
    assert not (tmp_path / FIT_CHECKPOINT).exists()


def test_cost_lines_set_each_tasks_finished_cells_against_the_constant_estimate():
    """Per task: distinct finished cells (a cell's rows counted once, a lost worker's NaN left out), the
    estimate ``work × seconds_per_step`` and the wall seconds they took."""
    from runner.experiments import Experiment
    from runner.reporting import cost_lines

    experiment = Experiment("costs", lambda: [], lambda cell, workdir: [], seconds_per_step=1e-3)
    rows = []
    for seed, wall in ((0, 3600.0), (1, 1800.0)):
        cell = Cell.make("costs", "Hopper-v4", "slil", 4, seed, 1_800_000)  # estimated 1,800 s each
        rows += [{**cell.columns(), "package": "p", "wall_s": str(wall), "env_steps": str(s)} for s in (1, 2)]
    lost = Cell.make("costs", "Walker2d-v4", "slil", 4, 0, 1_000_000)
    rows.append({**lost.columns(), "package": "p", "wall_s": "nan", "env_steps": "0"})
    assert cost_lines(rows, experiment)[2:] == ["| Hopper-v4 | 2 | 1.00 | 1.50 | 1.50 |"]
    assert cost_lines([], experiment)[2:] == ["| — | 0 | | | |"]


def test_a_resumed_cell_costs_its_training_over_every_attempt_not_its_last_attempts_wall_time():
    """``wall_s`` times only the attempt that finished a cell; its curve's ``train_s`` sums every attempt's
    training, so a cell resumed near its end is counted by that (the larger) in the cost table and the
    estimate."""
    from runner.dispatch import estimate_seconds
    from runner.experiments import Experiment
    from runner.reporting import cost_lines

    experiment = Experiment("costs", lambda: [], lambda cell, workdir: [], seconds_per_step=1e-3)
    cell = Cell.make("costs", "Walker2d-v4", "gail", 4, 0, 1_800_000)
    rows = [{**cell.columns(), "package": "p", "wall_s": "900.0", "env_steps": str(s), "train_s": str(t)}
            for s, t in ((900_000, 3000.0), (1_800_000, 5400.0))]
    assert cost_lines(rows, experiment)[2:] == ["| Walker2d-v4 | 1 | 0.50 | 1.50 | 3.00 |"]
    assert estimate_seconds(experiment, cell, rows) == pytest.approx(5400.0)


def test_the_estimate_takes_a_methods_rate_from_its_own_task_then_another_task_then_the_constant():
    from runner.dispatch import estimate_seconds
    from runner.experiments import Experiment

    experiment = Experiment("costs", lambda: [], lambda cell, workdir: [], seconds_per_step=1e-3)

    def finished(task, method, wall):
        cell = Cell.make("costs", task, method, 4, 0, 1_000_000)
        return {**cell.columns(), "package": "p", "wall_s": str(wall), "env_steps": "1000000"}

    rows = [finished("Walker2d-v4", "gail", 10_000.0), finished("Hopper-v4", "gail", 6_000.0),
            finished("Walker2d-v4", "slil", 2_000.0)]
    walker, hopper = (Cell.make("costs", task, "gail", 18, 1, 500_000) for task in ("Walker2d-v4", "Hopper-v4"))
    assert estimate_seconds(experiment, walker, rows) == pytest.approx(5_000.0)  # its own task's rate
    assert estimate_seconds(experiment, hopper, rows[:1]) == pytest.approx(5_000.0)  # Walker2d's gail rate
    assert estimate_seconds(experiment, Cell.make("costs", "Hopper-v4", "bc", 4, 0, 500_000),
                            rows) == pytest.approx(500.0)  # no bc cell finished: the constant
