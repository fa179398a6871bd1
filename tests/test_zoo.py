import ast
import inspect
import subprocess
import sys

import numpy as np
import pytest
import yaml
from stable_baselines3 import PPO

from sb3_slil import DCNF, SLIL
from sb3_slil.tasks import TASK_IDS
from sb3_slil.zoo import HYPERPARAMS

# RL-Zoo entry keys that configure the experiment rather than the algorithm (ExperimentManager consumes them)
ZOO_KEYS = {"n_timesteps", "policy", "normalize", "n_envs", "env_wrapper", "frame_stack", "callback",
            "vec_env_wrapper", "normalize_kwargs"}


def _entries():
    return yaml.safe_load(HYPERPARAMS.read_text())


def test_yaml_has_an_entry_for_each_task():
    assert set(TASK_IDS) <= set(_entries())


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_every_yaml_key_is_a_real_slil_or_ppo_argument(env_id):
    entry = _entries()[env_id]
    arguments = set(inspect.signature(SLIL.__init__).parameters) | set(inspect.signature(PPO.__init__).parameters)
    unknown = set(entry) - arguments - ZOO_KEYS
    assert not unknown, f"{env_id}: keys {sorted(unknown)} are not SLIL or PPO arguments"
    if isinstance(entry.get("normalize"), str):
        assert isinstance(ast.literal_eval(entry["normalize"]), dict)
    assert entry["lambda_gate"] >= 1
    from sb3_slil.rewards import REWARD_MODES

    assert entry.get("reward", "soft") in REWARD_MODES


def test_repository_yaml_is_the_packaged_one():
    from pathlib import Path

    repo_copy = Path(__file__).resolve().parent.parent / "hyperparams" / "slil.yml"
    assert repo_copy.read_text() == HYPERPARAMS.read_text()


def test_registration_happens_on_rl_zoo_import_only():
    code = ("import sys\n"
            "assert 'sb3_slil' not in sys.modules and 'torch' not in sys.modules\n"
            "from rl_zoo3.utils import ALGOS\n"
            "from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER\n"
            "print(ALGOS['slil'].__name__, 'slil' in HYPERPARAMS_SAMPLER)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "SLIL True", out.stderr


@pytest.fixture(scope="module")
def cartpole_flow(tmp_path_factory):
    from sb3_slil.experts import load_demonstrations
    from sb3_slil.metrics import trajectory_states

    states = trajectory_states(load_demonstrations("CartPole-v1"), include_last=True)
    path = tmp_path_factory.mktemp("flow") / "cartpole.zip"
    DCNF(4, hidden_dims=(8,), device="cpu").fit(states, n_iterations=10, progress_bar=False).save(path)
    return path


def test_rl_zoo_train_and_enjoy_in_a_subprocess(cartpole_flow, tmp_path):
    logs = tmp_path / "logs"
    train = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "slil", "--env", "CartPole-v1", "-n", "256", "-f",
         str(logs), "--eval-freq", "-1", "-params", f"flow:'{cartpole_flow}'", "n_envs:2", "n_steps:32",
         "reward:'calibrated'"],
        capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stdout[-2000:] + train.stderr[-2000:]
    assert f"Loading hyperparameters from: {HYPERPARAMS}" in train.stdout
    model_path = logs / "slil" / "CartPole-v1_1" / "CartPole-v1.zip"
    assert model_path.is_file()
    model = SLIL.load(model_path, device="cpu")
    assert model.lambda_gate == 2 and model.num_timesteps == 256
    assert model.reward == "calibrated"  # a reward mode chosen in the zoo config reaches the model
    enjoy = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "slil", "--env", "CartPole-v1", "-f", str(logs), "-n",
         "50", "--no-render"], capture_output=True, text=True, timeout=300)
    assert enjoy.returncode == 0, enjoy.stdout[-2000:] + enjoy.stderr[-2000:]


def test_slil_sampler_adds_its_own_hyperparameters():
    import optuna
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    trial = optuna.trial.FixedTrial({"batch_size": 64, "n_steps": 256, "gamma": 0.99, "learning_rate": 1e-3,
                                     "ent_coef": 1e-3, "clip_range": 0.2, "n_epochs": 5, "gae_lambda": 0.95,
                                     "max_grad_norm": 0.5, "vf_coef": 0.5, "net_arch": "small",
                                     "activation_fn": "tanh", "log_std_init": -1.5, "lambda_gate": 3,
                                     "bc_coef": 2.0, "bc_batch_size": 128})
    params = HYPERPARAMS_SAMPLER["slil"](trial, 1, 1, {})
    assert params["lambda_gate"] == 3 and params["bc_coef"] == 2.0 and params["bc_batch_size"] == 128
    assert params["policy_kwargs"]["log_std_init"] == -1.5  # log σ₀, which RL-Zoo's PPO sampler leaves out
    assert set(params) - set(inspect.signature(SLIL.__init__).parameters) - set(
        inspect.signature(PPO.__init__).parameters) == set()
    assert np.isfinite(params["learning_rate"])
