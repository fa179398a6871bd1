"""The tuning driver (benchmarks/tune.py): the objective's score, every method's sampler, resuming a study, and a
best trial written into a hyperparameters file and read back."""

import json
import time

import optuna
import pytest

import tune  # benchmarks/tune.py: pytest's pythonpath (pyproject.toml) has benchmarks/
from runner.cells import Cell
from runner.provenance import without_named_entries
from runner.seeds import EVAL_OFFSET, assert_disjoint
from sb3_slil.baselines import make_learner
from sb3_slil.common.zoo_config import entry_hyperparams, slil_hyperparams_file, zoo_config

TASK = "Walker2d-v4"
#: the tests below ask and tell trials by hand on a storage with heartbeats, which Optuna means for optimize()
HAND_MADE = pytest.mark.filterwarnings("ignore:Heartbeat of storage is supposed to be used with Study.optimize")
#: a learner small enough for a test, put over whatever the real sampler drew
TINY_PPO = {"n_steps": 64, "batch_size": 32, "n_epochs": 1,
            "policy_kwargs": "dict(net_arch=[16], activation_fn=nn.ReLU, log_std_init=-1.0)"}
TINY_BC = {"n_epochs": 1, "batch_size": 256, "policy_kwargs": "dict(net_arch=[16])"}


def _tiny(trial, method, task):
    params = tune.sample_hyperparams(trial, method, task)  # every knob drawn, as in a real trial
    return {**params, **(TINY_BC if method == "bc" else TINY_PPO)}


def _storage(tmp_path, name="study"):
    return f"sqlite:///{tmp_path / f'{name}.db'}"


def test_objective_is_the_scaled_return_of_unseen_seed_episodes(tmp_path):
    from runner.train import last_checkpoint, reopen_learner
    from sb3_slil.common.paths import cache_dir
    from sb3_slil.experts.evaluation import evaluate_learner

    protocol = tune.Protocol("pwil_ppo", TASK, 4, timesteps=256, eval_every=128, eval_episodes=2)
    study = tune.run(protocol, n_trials=1, storage=_storage(tmp_path), keep=True, sample=_tiny, sampler_seed=0)
    (trial,) = study.trials
    assert trial.state == optuna.trial.TrialState.COMPLETE
    assert sorted(trial.intermediate_values) == [1, 2]  # one report per evaluation, for the pruner
    attrs = trial.user_attrs
    assert attrs["seed"] == tune.FIRST_SEED and [s for s, _ in attrs["curve"]] == [128, 256]
    first, last = attrs["eval_env_seeds"]
    eval_seeds = list(range(first, last + 1))
    assert len(eval_seeds) == 2 and first >= EVAL_OFFSET
    assert attrs["train_env_seeds"] and not set(attrs["train_env_seeds"]) & set(eval_seeds)
    assert_disjoint(attrs["train_env_seeds"], eval_seeds)
    # the value is what evaluate_learner gives the trained learner on those seeds, with the env's own reward
    cell = Cell.make(tune.EXPERIMENT, TASK, "pwil_ppo", 4, attrs["seed"], 256, attrs["hyperparams"])
    learner = reopen_learner(cell, last_checkpoint(cache_dir() / "tuning" / study.study_name / "trial-0"))
    result = evaluate_learner(learner, TASK, 2, first, learner.get_vec_normalize_env())
    assert trial.value == pytest.approx(result["scaled_return"], abs=1e-6)
    assert attrs["mean_return"] == pytest.approx(result["mean_return"], abs=1e-6)
    # the sampled learner is the one that trained: its reward normalization and its log σ₀
    assert learner.get_vec_normalize_env().norm_reward == attrs["hyperparams"]["normalize"]["norm_reward"]
    assert learner.policy_kwargs["log_std_init"] == -1.0
    assert learner.learning_rate == attrs["hyperparams"]["learning_rate"]


@pytest.mark.parametrize("method", tune.METHODS)
def test_each_sampler_yields_settings_its_builder_takes(method):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3), direction="maximize")
    for _ in range(2):
        trial = study.ask()
        params = tune.sample_hyperparams(trial, method, TASK)
        assert json.loads(json.dumps(params)) == params  # JSON data: a cell's overrides, a trial attribute
        Cell.make(tune.EXPERIMENT, TASK, method, 4, 0, 1000, params)
        assert "log_std_init" in trial.params and "learning_rate" in trial.params and "net_arch" in trial.params
        assert ("norm_reward" in trial.params) == tune.normalizes_reward(method) == ("normalize" in params)
        # SLIL's flow for 4 demonstrations is fitted on first use (minutes): the bundled flow builds the same class
        learner = make_learner(method, TASK, n_demonstrations=None if method == "slil" else 4, seed=0,
                               device="cpu", **params)
        log_std = learner.policy.log_std.detach().numpy()
        assert log_std == pytest.approx(trial.params["log_std_init"])
        if method == "gail":
            assert learner.disc_lr == trial.params["disc_lr"]
            assert learner.trainer.gen_train_timesteps == trial.params["gen_train_timesteps"]
        study.tell(trial, 0.0)
    assert {"slil", "kde", "dril", "pwil_ppo", "gail", "bc"} <= set(tune.METHODS)


@HAND_MADE
def test_a_named_search_draws_its_knob_into_a_study_and_an_entry_of_its_own(tmp_path, monkeypatch):
    protocol = tune.Protocol("gail", TASK, 4, search="grad-penalty")
    assert protocol.default_study() == "gail-Walker2d-v4-n4-grad-penalty"
    assert protocol.default_entry() == "Walker2d-v4-grad-penalty-tuned"
    assert "search" not in tune.Protocol("gail", TASK, 4).attrs()  # the studies made before searches still match
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0), direction="maximize")
    trial = study.ask()
    params = tune.sample_hyperparams(trial, "gail", TASK, "grad-penalty")
    assert params["disc_grad_penalty"] == trial.params["disc_grad_penalty"]
    assert 0.1 <= params["disc_grad_penalty"] <= 100
    assert "disc_lr" in params and "log_std_init" in trial.params  # GAIL's own space is inside it
    assert "disc_grad_penalty" not in tune.sample_hyperparams(study.ask(), "gail", TASK)
    learner = make_learner("gail", TASK, n_demonstrations=4, seed=0, device="cpu", **params)
    assert learner.disc_grad_penalty == params["disc_grad_penalty"]
    # a study keeps its space: the unpenalized study refuses the search, and the search refuses a method without it
    storage = _storage(tmp_path)
    tune.open_study(tune.Protocol("gail", TASK, 4), storage=storage)
    with pytest.raises(tune.TuningError, match="search=None there, 'grad-penalty' here"):
        tune.open_study(protocol, study="gail-Walker2d-v4-n4", storage=storage)
    with pytest.raises(tune.TuningError, match="kde has no search but its own"):
        tune.Protocol("kde", TASK, 4, search="grad-penalty")
    # the objective draws from the protocol's search
    seen = []

    def recording(trial, method, task, search=None):
        seen.append(search)
        raise RuntimeError("drawn")

    monkeypatch.setattr(tune, "sample_hyperparams", recording)
    with pytest.raises(RuntimeError, match="drawn"):
        tune.run(protocol, n_trials=1, storage=_storage(tmp_path, "penalized"))
    assert seen == ["grad-penalty"]
    # its entry is its own, and the entry's first line names the command that rewrites it, search included
    monkeypatch.undo()
    storage = _storage(tmp_path, "written")
    _finished_study(protocol, storage, "gail", [0.2])
    path = tmp_path / "gail.yml"
    tune.write_best(protocol, storage=storage, path=path)
    assert "Walker2d-v4-grad-penalty-tuned: written by `python benchmarks/tune.py write --method gail --search " \
           "grad-penalty` (--force)" in path.read_text()


def test_a_study_resumes_from_its_file_and_refuses_another_protocol(tmp_path):
    protocol = tune.Protocol("bc", TASK, 4, eval_episodes=2)
    storage = _storage(tmp_path)
    tune.run(protocol, n_trials=1, storage=storage, sample=_tiny, sampler_seed=0)
    study = tune.run(protocol, n_trials=1, storage=storage, sample=_tiny)  # a later process goes on with it
    assert tune.counts(study)["complete"] == 2 and [t.number for t in study.trials] == [0, 1]
    assert {t.user_attrs["seed"] for t in study.trials} == {tune.FIRST_SEED, tune.FIRST_SEED + 1}
    assert len(tune.run(protocol, max_total_trials=2, storage=storage, sample=_tiny).trials) == 2  # budget met
    with pytest.raises(tune.TuningError, match="another protocol.*eval_episodes=2 there, 3 here"):
        tune.open_study(tune.Protocol("bc", TASK, 4, eval_episodes=3), storage=storage)
    assert "study bc-Walker2d-v4-n4: 2 complete" in tune.show(protocol, storage=storage)


def _killed_trial(protocol, storage, monkeypatch, draw: bool):
    """A trial whose process was killed (a heartbeat once, then none) and is stale now; ``draw``: after it drew
    its settings, which are returned (else before, and None)."""
    study = tune.open_study(protocol, storage=storage)
    dead = study.ask()
    drawn = tune.sample_hyperparams(dead, protocol.method, TASK) if draw else None
    study._storage.record_heartbeat(dead._trial_id)
    monkeypatch.setattr(tune, "GRACE_PERIOD", 1)
    time.sleep(2.5)
    return drawn


@HAND_MADE
def test_a_killed_trial_is_marked_failed_and_not_counted(tmp_path, monkeypatch):
    protocol = tune.Protocol("bc", TASK, 4, eval_episodes=2)
    storage = _storage(tmp_path)
    _killed_trial(protocol, storage, monkeypatch, draw=False)
    study = tune.run(protocol, max_total_trials=1, storage=storage, sample=_tiny, sampler_seed=0)
    states = [t.state for t in study.trials]
    assert states == [optuna.trial.TrialState.FAIL, optuna.trial.TrialState.COMPLETE]


@HAND_MADE
def test_a_stopped_trials_settings_run_again_first_and_count(tmp_path, monkeypatch):
    protocol = tune.Protocol("bc", TASK, 4, eval_episodes=2)
    storage = _storage(tmp_path)
    drawn = _killed_trial(protocol, storage, monkeypatch, draw=True)
    study = tune.run(protocol, max_total_trials=1, storage=storage, sample=_tiny, sampler_seed=0)
    first, retry = study.trials
    assert first.state == optuna.trial.TrialState.FAIL and retry.state == optuna.trial.TrialState.COMPLETE
    assert retry.params == first.params and retry.user_attrs["retry_of"] == 0
    assert retry.user_attrs["hyperparams"] == {**drawn, **TINY_BC}
    assert retry.user_attrs["seed"] == tune.trial_seed(1)  # a new trial: its own seeds
    assert "(retry of trial 0)" in tune.show(protocol, storage=storage)
    assert tune.queue_stopped(study) == []  # scored now: not queued again


@HAND_MADE
def test_a_setting_that_keeps_failing_is_retried_at_most_max_retries_times(tmp_path):
    study = tune.open_study(tune.Protocol("bc", TASK, 4), storage=_storage(tmp_path))
    trial = study.ask()
    drawn = tune.sample_hyperparams(trial, "bc", TASK)
    study.tell(trial, state=optuna.trial.TrialState.FAIL)
    assert tune.MAX_RETRIES >= 1
    for attempt in range(tune.MAX_RETRIES):
        assert tune.queue_stopped(study) == [attempt]  # the latest failure of the setting is what it names
        assert tune.queue_stopped(study) == []  # a waiting retry is not queued twice
        retry = study.ask()  # the queued settings come first, and the sampler draws them
        assert tune.sample_hyperparams(retry, "bc", TASK) == drawn and retry.user_attrs["retry_of"] == 0
        study.tell(retry, state=optuna.trial.TrialState.FAIL)
    assert tune.queue_stopped(study) == []  # tried MAX_RETRIES times: given up
    assert tune.queue_stopped(study, max_retries=tune.MAX_RETRIES + 1) == [tune.MAX_RETRIES]


def test_a_study_of_another_program_is_refused(tmp_path):
    storage = _storage(tmp_path)
    other = optuna.create_study(storage=storage, study_name="bc-Walker2d-v4-n4", direction="maximize")
    other.add_trial(optuna.trial.create_trial(value=1234.0))  # a raw return, as RL-Zoo's -optimize scores
    with pytest.raises(tune.TuningError, match="not made by benchmarks/tune.py"):
        tune.open_study(tune.Protocol("bc", TASK, 4), storage=storage)


def _finished_study(protocol, storage, method, values):
    """A study with complete trials of sampled settings, without training (the writer reads attributes only)."""
    study = tune.open_study(protocol, storage=storage)
    for value in values:
        trial = study.ask()
        trial.set_user_attr("hyperparams", tune.sample_hyperparams(trial, method, TASK))
        seeds = tune.evaluation_env_seeds(tune.trial_seed(trial.number), protocol.eval_episodes)
        trial.set_user_attr("eval_env_seeds", [seeds[0], seeds[-1]])
        study.tell(trial, value)
    return study


@HAND_MADE
def test_the_best_trial_is_written_as_a_named_entry_and_read_back(tmp_path):
    protocol = tune.Protocol("dril", TASK, 4)
    storage = _storage(tmp_path)
    study = _finished_study(protocol, storage, "dril", [0.2, 0.7, 0.4])
    best = study.trials[1].user_attrs["hyperparams"]
    path = tmp_path / "dril.yml"
    # the repository's file less its own named entries (DRIL's Walker2d-v4-tuned since session 26): the file as
    # a first write finds it
    source = tune.REPOSITORY / "sb3_slil" / "data" / "hyperparams" / "dril.yml"
    path.write_text(without_named_entries(source.read_text()))
    before = path.read_text()
    tune.write_best(protocol, storage=storage, path=path)
    text = path.read_text()
    assert text.startswith(before.rstrip("\n"))  # every old entry, anchor and comment stays as it was
    assert "Trial 1: scaled return 0.700" in text and "each 200,000 env steps on Walker2d-v4" in text
    assert zoo_config(path, TASK) == zoo_config(tune.REPOSITORY / "hyperparams" / "dril.yml", TASK)
    # the project's readers: RL-Zoo's split, and make_learner's keyword arguments
    config = zoo_config(path, f"{TASK}-tuned")
    assert config.normalize_kwargs == {**best["normalize"], "gamma": best["gamma"]}
    assert config.algo_kwargs["learning_rate"] == best["learning_rate"]
    assert config.algo_kwargs["policy_kwargs"]["log_std_init"] == study.trials[1].params["log_std_init"]
    entry = entry_hyperparams("dril", f"{TASK}-tuned", path=path)
    assert {k: entry[k] for k in best if k != "normalize"} == {k: v for k, v in best.items() if k != "normalize"}
    slil_keys = set(zoo_config(slil_hyperparams_file(), TASK).algo_kwargs) - set(config.algo_kwargs)
    assert "lambda_gate" in slil_keys  # DRIL's builder drops SLIL's own keys, so its entry has none
    learner = make_learner("dril", TASK, n_demonstrations=4, seed=0, device="cpu", **entry)
    assert learner.learning_rate == best["learning_rate"] and learner.n_epochs == best["n_epochs"]
    # written once; replaced only when asked, as one block
    with pytest.raises(ValueError, match="has an entry 'Walker2d-v4-tuned' already"):
        tune.write_best(protocol, storage=storage, path=path)
    tune.write_best(protocol, storage=storage, path=path, force=True)
    assert path.read_text().count(f"\n{TASK}-tuned:") == 1


@HAND_MADE
def test_a_method_without_a_file_gets_one_for_its_named_entries(tmp_path):
    protocol = tune.Protocol("bc", TASK, 4)
    storage = _storage(tmp_path)
    study = _finished_study(protocol, storage, "bc", [0.5])
    path = tmp_path / "bc.yml"
    tune.write_best(protocol, storage=storage, path=path)
    assert path.read_text().startswith("# bc hyperparameters in RL-Zoo's format: named entries only")
    assert "written by `python benchmarks/tune.py write --method bc` (--force)" in path.read_text()
    entry = entry_hyperparams("bc", f"{TASK}-tuned", path=path)
    assert entry == study.best_trial.user_attrs["hyperparams"]
    learner = make_learner("bc", TASK, n_demonstrations=4, seed=0, device="cpu", **entry)
    assert learner.n_epochs == entry["n_epochs"] and learner.batch_size == entry["batch_size"]


@HAND_MADE
def test_a_chosen_trial_is_written_with_the_best_and_the_reason_in_its_comment(tmp_path):
    protocol = tune.Protocol("bc", TASK, 4)
    storage = _storage(tmp_path)
    study = _finished_study(protocol, storage, "bc", [0.5, 0.9, 0.85])
    path = tmp_path / "bc.yml"
    with pytest.raises(tune.TuningError, match="not the best trial .1, 0.900.: say why with --reason"):
        tune.write_best(protocol, storage=storage, path=path, trial=2)
    with pytest.raises(tune.TuningError, match="--trial 7 is not a complete trial .complete: 0, 1, 2."):
        tune.write_best(protocol, storage=storage, path=path, trial=7, reason="x")
    with pytest.raises(tune.TuningError, match="--reason explains a --trial other than the best"):
        tune.write_best(protocol, storage=storage, path=path, trial=1, reason="x")
    assert not path.exists()
    tune.write_best(protocol, storage=storage, path=path, trial=2, reason="within noise, a tenth of the cost")
    text = path.read_text()
    assert "Tuned " in text and "chosen from 3 complete and 0 pruned trials" in text
    assert "Trial 2: scaled return 0.850" in text
    assert "# Not the best trial: trial 1 scored 0.900. Why: within noise, a tenth of the cost\n" in text
    assert entry_hyperparams("bc", f"{TASK}-tuned", path=path) == study.trials[2].user_attrs["hyperparams"]
    # the best trial itself needs no reason, and its comment names no other
    tune.write_best(protocol, storage=storage, path=path, entry=f"{TASK}-best-tuned", trial=1)
    assert text.count("Not the best") == path.read_text().count("Not the best") == 1


def test_cli_refuses_bad_input_in_one_line(capsys):
    assert tune.main(["run", "--method", "pwil"]) == 2
    assert "SAC's PWIL is left out of the first pass" in capsys.readouterr().err
    assert tune.main(["run", "--method", "gpril"]) == 2
    assert "GPRIL has no PPO to tune and no sampler of its own" in capsys.readouterr().err
    assert tune.main(["run", "--method", "slil", "--timesteps", "0"]) == 2
    assert "timesteps must be a positive whole number" in capsys.readouterr().err


def test_write_refuses_an_entry_name_an_env_id_could_be(tmp_path):
    """A named entry is left out of the package version (runner.provenance), so it must never be read by env id."""
    protocol = tune.Protocol("bc", TASK, 4, eval_episodes=2)
    for name in ("Walker2d-v4", "Swimmer-v4", "mine"):
        with pytest.raises(tune.TuningError, match="ends in '-tuned'"):
            tune.write_best(protocol, storage=_storage(tmp_path), entry=name, path=tmp_path / "bc.yml")
    assert not (tmp_path / "bc.yml").exists()


def test_the_time_limit_passes_through_a_broad_except():
    """The alarm can fire anywhere in a trial, also inside code that turns every Exception into its own error
    (the demonstration reader does): it must still reach the trial and prune it."""
    with pytest.raises(tune._TimeUp):
        with tune._time_limit(0.05 / 60):
            try:
                time.sleep(2)
            except Exception:  # noqa: BLE001 - what such a reader does
                pass


def test_a_trial_past_its_time_limit_is_pruned_and_counted(tmp_path):
    protocol = tune.Protocol("pwil_ppo", TASK, 4, timesteps=256, eval_every=128, eval_episodes=2)
    study = tune.run(protocol, n_trials=1, storage=_storage(tmp_path), sample=_tiny, sampler_seed=0,
                     trial_minutes=0.2 / 60)  # building the learner alone takes longer
    (trial,) = study.trials
    assert trial.state == optuna.trial.TrialState.PRUNED
    assert "still training after" in trial.user_attrs["error"] and trial.user_attrs["trial_minutes"] == 0.2 / 60
    assert trial.user_attrs["train_s"] < 5  # cut at the limit (the whole trial takes longer)
    assert tune.counts(study)["pruned"] == 1  # it counts towards --max-total-trials
    import signal

    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)  # the alarm is off again


def test_run_trains_on_one_thread(monkeypatch):
    import signal

    import torch

    monkeypatch.setattr(signal, "signal", lambda *args: None)  # keep pytest's own SIGTERM handling
    seen = []
    monkeypatch.setattr(tune, "run", lambda *args, **kwargs: seen.append(torch.get_num_threads()))
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert tune.main(["run", "--method", "bc", "--n-trials", "1"]) == 0
    finally:
        torch.set_num_threads(before)
    assert seen == [1]  # a trial beside a sweep's cell takes one core, as a runner worker
