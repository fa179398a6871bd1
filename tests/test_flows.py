import json
import math
import pickle
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import torch

from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows import DCNF, FlowFileError, SolverConfig, dcnf_sigma
from sb3_slil.flows.cnf import CNF
from sb3_slil.flows.noise import NoiseSchedule
from sb3_slil.flows.odefunc import (
    ODEFunction,
    ODENet,
    autograd_divergence,
    exact_divergence,
    hutchinson_divergence,
)
from sb3_slil.flows.serialization import METADATA, WEIGHTS


def _ring(n=600, seed=0):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.cos(theta), np.sin(theta), 0.1 * rng.normal(size=n)], 1).astype(np.float32)


@pytest.fixture(scope="module")
def trained():
    return DCNF(3, hidden_dims=(16,), seed=0, device="cpu").fit(_ring(), n_iterations=30, batch_size=128,
                                                                 eval_every=10, progress_bar=False)


@pytest.mark.parametrize("hidden", [(8,), (8, 8), (6, 5, 4)])
def test_exact_divergence_equals_autograd_trace(hidden):
    torch.manual_seed(0)
    func = ODEFunction(ODENet(4, hidden, context_dim=2)).double()
    z = torch.randn(9, 4, dtype=torch.float64)
    context = torch.rand(9, 2, dtype=torch.float64)
    f_exact, tr_exact = exact_divergence(func, z, context)
    f_ref, tr_ref = autograd_divergence(func, z, context)
    torch.testing.assert_close(f_exact, f_ref)
    torch.testing.assert_close(tr_exact, tr_ref)


def test_hutchinson_agrees_with_exact_on_average():
    torch.manual_seed(0)
    func = ODEFunction(ODENet(5, (16,))).double()
    z = torch.randn(4, 5, dtype=torch.float64).repeat(20000, 1)
    context = torch.full((len(z), 1), 0.3, dtype=torch.float64)
    func.new_probe(z)
    _, tr_h = hutchinson_divergence(func, z, context)
    _, tr_e = exact_divergence(func, z, context)
    estimate = tr_h.view(20000, 4).mean(0)
    spread = tr_h.view(20000, 4).std(0) / math.sqrt(20000)
    assert torch.all((estimate - tr_e[:4]).abs() < 4 * spread + 1e-6)


def test_zero_dynamics_give_the_base_gaussian():
    flow = DCNF(3, hidden_dims=(8,), device="cpu")
    for p in flow.func.parameters():
        torch.nn.init.zeros_(p)
    x = np.random.default_rng(0).normal(size=(10, 3)).astype(np.float32)
    expected = -0.5 * (x**2).sum(1) - 1.5 * np.log(2 * np.pi)
    np.testing.assert_allclose(flow.log_prob(x), expected, rtol=1e-5)
    np.testing.assert_allclose(flow.encode(x), x, atol=1e-6)


def test_log_prob_is_a_density_in_one_dimension(trained):
    """exp(log_prob) of a 1-D flow integrates to one (change of variables done right, standardization included)."""
    data = np.random.default_rng(1).normal(3.0, 2.0, size=(400, 1)).astype(np.float32)
    flow = DCNF(1, hidden_dims=(8,), seed=1, device="cpu").fit(data, n_iterations=20, batch_size=64,
                                                               progress_bar=False)
    grid = np.linspace(-12, 18, 4001, dtype=np.float32)[:, None]
    density = np.exp(flow.log_prob(grid))
    assert abs(np.trapezoid(density, grid[:, 0]) - 1.0) < 1e-2


def test_shapes_and_types(trained):
    x = _ring(5)
    out = trained.log_prob(x)
    assert isinstance(out, np.ndarray) and out.shape == (5,)
    out_t = trained.log_prob(torch.as_tensor(x))
    assert isinstance(out_t, torch.Tensor) and out_t.shape == (5,)
    assert trained.sample(7).shape == (7, 3)
    assert trained.encode(x).shape == (5, 3)
    assert trained.log_prob(x[0]).shape == (1,)
    with pytest.raises(ValueError, match=r"shape \(5, 4\), this flow expects \(n, 3\)"):
        trained.log_prob(np.zeros((5, 4)))


def test_gradients_reach_every_parameter():
    for variant, divergence in [("dcnf", "exact"), ("softflow", "exact"), ("cnf", "hutchinson")]:
        flow = DCNF(3, variant=variant, hidden_dims=(8, 8), train_divergence=divergence, device="cpu")
        flow.func.train()
        flow.func.divergence = divergence
        x = torch.randn(16, 3)
        flow.func.sigma = torch.rand(16, 1)
        flow.func.new_probe(x)
        z, trace = flow.cnf.integrate(x, flow.solver)
        (-(trace - 0.5 * (z**2).sum(1)).mean()).backward()
        for name, p in flow.func.named_parameters():
            assert p.grad is not None and p.grad.abs().sum() > 0, f"{variant}: no gradient for {name}"


def test_sigma_schedule_follows_algorithm_1():
    L, sigma1 = 10, 0.5
    sigmas = [dcnf_sigma(i, sigma1, L) for i in range(1, L + 1)]
    np.testing.assert_allclose(sigmas, sigma1 - sigma1 / L * np.arange(L))
    assert sigmas[0] == sigma1 and sigmas[-1] == pytest.approx(sigma1 / L)
    schedule = NoiseSchedule("dcnf", sigma1, L)
    assert torch.all(schedule.sigma(3, 4) == sigmas[2])
    assert torch.all(NoiseSchedule("cnf", sigma1, L).sigma(1, 4) == 0)
    soft = NoiseSchedule("softflow", sigma1, L).sigma(1, 1000, torch.Generator().manual_seed(0))
    assert soft.min() >= 0 and soft.max() <= sigma1 and soft.std() > 0.1


def test_training_logs_the_sigma_it_used():
    flow = DCNF(3, hidden_dims=(8,), sigma_start=0.4, device="cpu")
    flow.fit(_ring(200), n_iterations=8, batch_size=32, progress_bar=False, eval_every=4)
    np.testing.assert_allclose([h["sigma"] for h in flow.history], [dcnf_sigma(i, 0.4, 8) for i in range(1, 9)],
                               rtol=1e-6)
    assert all(h["nfe"] == 4 * flow.solver.n_steps for h in flow.history)
    assert "val_log_prob" in flow.history[3]


def test_fit_improves_held_out_likelihood():
    data = _ring(800)
    flow = DCNF(3, hidden_dims=(32,), seed=0, device="cpu")
    before = flow.log_prob(data[:200]).mean()
    flow.fit(data[200:], n_iterations=60, batch_size=128, progress_bar=False, eval_every=20)
    assert flow.log_prob(data[:200]).mean() > before + 0.5


def test_seeded_training_is_deterministic():
    a = DCNF(3, hidden_dims=(8,), seed=3, device="cpu").fit(_ring(200), n_iterations=5, batch_size=32,
                                                            progress_bar=False)
    b = DCNF(3, hidden_dims=(8,), seed=3, device="cpu").fit(_ring(200), n_iterations=5, batch_size=32,
                                                            progress_bar=False)
    x = _ring(20, seed=5)
    assert np.array_equal(a.log_prob(x), b.log_prob(x))


def test_save_load_is_bitwise(trained, tmp_path):
    path = tmp_path / "flow.zip"
    trained.save(path)
    loaded = DCNF.load(path, device="cpu")
    x = _ring(50, seed=2)
    assert np.array_equal(trained.log_prob(x), loaded.log_prob(x))
    assert loaded.variant == trained.variant and loaded.hidden_dims == trained.hidden_dims
    with zipfile.ZipFile(path) as archive:
        assert sorted(archive.namelist()) == sorted([METADATA, WEIGHTS])
        meta = json.loads(archive.read(METADATA))
    assert meta["format_version"] == 1 and "torch" in meta["library_versions"]
    assert meta["training"]["iterations"] == 30


def _members(path):
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _write(path, members):
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def test_refuses_pickle_payload(trained, tmp_path):
    path = tmp_path / "flow.zip"
    trained.save(path)
    members = _members(path)
    members["data.pkl"] = pickle.dumps({"boom": 1})
    _write(path, members)
    with pytest.raises(FlowFileError, match="unexpected member 'data.pkl'"):
        DCNF.load(path)
    members.pop("data.pkl")
    buffer = tmp_path / "weights.pt"
    torch.save(trained.func.net.state_dict(), buffer)  # a torch (pickle) file in place of safetensors
    members[WEIGHTS] = buffer.read_bytes()
    meta = json.loads(members[METADATA])
    import hashlib

    meta["checksums"][WEIGHTS] = hashlib.sha256(members[WEIGHTS]).hexdigest()
    members[METADATA] = json.dumps(meta)
    _write(path, members)
    with pytest.raises(FlowFileError, match="is not a safetensors file"):
        DCNF.load(path)


def test_refuses_bad_checksum(trained, tmp_path):
    path = tmp_path / "flow.zip"
    trained.save(path)
    members = _members(path)
    weights = bytearray(members[WEIGHTS])
    weights[-1] ^= 1
    members[WEIGHTS] = bytes(weights)
    _write(path, members)
    with pytest.raises(FlowFileError, match="checksum"):
        DCNF.load(path)


def test_refuses_truncated_zip(trained, tmp_path):
    path = tmp_path / "flow.zip"
    trained.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FlowFileError, match="not a readable flow zip"):
        DCNF.load(path)


def test_refuses_oversized_member(trained, tmp_path, monkeypatch):
    import sb3_slil.flows.serialization as serialization

    path = tmp_path / "flow.zip"
    trained.save(path)
    monkeypatch.setattr(serialization, "MAX_WEIGHTS_BYTES", 100)
    with pytest.raises(FlowFileError, match="over the 100-byte limit"):
        DCNF.load(path)


def test_refuses_shape_that_does_not_fit(trained, tmp_path):
    path = tmp_path / "flow.zip"
    trained.save(path)
    members = _members(path)
    meta = json.loads(members[METADATA])
    meta["architecture"]["hidden_dims"] = [17]
    members[METADATA] = json.dumps(meta)
    _write(path, members)
    with pytest.raises(FlowFileError, match=r"has shape .* needs"):
        DCNF.load(path)


def test_refuses_future_version_and_missing_file(trained, tmp_path):
    with pytest.raises(FlowFileError, match="no such flow file"):
        DCNF.load(tmp_path / "none.zip")
    path = tmp_path / "flow.zip"
    trained.save(path)
    members = _members(path)
    meta = json.loads(members[METADATA])
    meta["format_version"] = 99
    members[METADATA] = json.dumps(meta)
    _write(path, members)
    with pytest.raises(FlowFileError, match="format_version 99"):
        DCNF.load(path)


def test_save_is_atomic(trained, tmp_path, monkeypatch):
    path = tmp_path / "flow.zip"
    trained.save(path)
    before = path.read_bytes()

    def crash(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(zipfile.ZipFile, "writestr", crash)
    with pytest.raises(KeyboardInterrupt):
        trained.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["flow.zip"]


def test_step_bound_and_finite_results_hold_under_python_optimize(tmp_path):
    code = (
        "import numpy as np, torch\n"
        "from sb3_slil.flows import DCNF, SolverConfig, NFELimitExceeded\n"
        "f = DCNF(2, hidden_dims=(8,), device='cpu')\n"
        "out = f.log_prob(np.array([[1e30, -1e30], [np.inf, 0.0], [np.nan, 0.0]], dtype=np.float32))\n"
        "assert not np.isnan(out).any()\n"
        "print('finite-ok', out.tolist())\n"
        "try:\n"
        "    f.log_prob(np.ones((2, 2), np.float32), solver=SolverConfig('dopri5', rtol=1e-12, atol=1e-12,"
        " max_nfe=5))\n"
        "except NFELimitExceeded as e:\n"
        "    print('bounded', e)\n"
    )
    out = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True)
    assert "finite-ok" in out.stdout, out.stderr
    assert "bounded ODE solve exceeded 5 function evaluations" in out.stdout, out.stderr


def test_reference_solver_agrees_with_fast_solver(trained):
    x = _ring(64, seed=3)
    fast = trained.log_prob(x)
    reference = trained.log_prob(x, solver=SolverConfig("dopri5", rtol=1e-7, atol=1e-7))
    assert np.abs(fast - reference).mean() < 0.05


def test_cnf_integrate_round_trip():
    torch.manual_seed(0)
    cnf = CNF(ODEFunction(ODENet(3, (8,))))
    x = torch.randn(5, 3)
    solver = SolverConfig("rk4", n_steps=16)
    z, _ = cnf.integrate(x, solver, with_trace=False)
    back, _ = cnf.integrate(z, solver, reverse=True, with_trace=False)
    torch.testing.assert_close(back, x, atol=1e-4, rtol=1e-4)


def test_cli_train_evaluate_info(tmp_path):
    out = tmp_path / "cp.zip"
    cli = [sys.executable, "-m", "sb3_slil.flows"]
    train = subprocess.run([*cli, "train", "--env", "CartPole-v1", "--n-trajectories", "2", "--iterations", "5",
                            "--hidden", "8", "--batch-size", "64", "--out", str(out), "--no-progress"],
                           capture_output=True, text=True)
    assert train.returncode == 0, train.stderr
    info = subprocess.run([*cli, "info", str(out)], capture_output=True, text=True, check=True)
    meta = json.loads(info.stdout)
    assert meta["env_id"] == "CartPole-v1" and meta["extra"] == {"n_trajectories": 2}
    assert meta["architecture"]["dim"] == 4 and meta["training"]["validation_split"] == "trajectory"
    evaluate = subprocess.run([*cli, "evaluate", str(out), "--env", "CartPole-v1", "--n-test", "50",
                               "--emd-points", "200"], capture_output=True, text=True)
    assert evaluate.returncode == 0, evaluate.stderr
    result = json.loads(evaluate.stdout)
    assert np.isfinite(result["test_log_likelihood"]) and result["emd_points"] == 200
    wrong = subprocess.run([*cli, "evaluate", str(out), "--env", "sb3_slil/Reacher1-v0"], capture_output=True,
                           text=True)
    assert wrong.returncode == 2 and "made for CartPole-v1, not sb3_slil/Reacher1-v0" in wrong.stderr
    assert len(wrong.stderr.strip().splitlines()) == 1
    other = subprocess.run([*cli, "evaluate", str(out), "--env", "sb3_slil/Reacher1-v0", "--allow-other-env"],
                           capture_output=True, text=True)
    assert other.returncode == 2 and "flow is for 4-dimensional states" in other.stderr


def _with_metadata(trained, tmp_path, change):
    path = tmp_path / "flow.zip"
    trained.save(path)
    members = _members(path)
    meta = json.loads(members[METADATA])
    change(meta)
    members[METADATA] = json.dumps(meta)
    _write(path, members)
    return path


@pytest.mark.parametrize("change, message", [
    (lambda m: m["architecture"].update(hidden_dims=[100000, 100000]), r"'architecture.hidden_dims' .* from 1 to"),
    (lambda m: m["architecture"].update(hidden_dims=[8] * 9), r"'architecture.hidden_dims' .* must list 1 to 8"),
    (lambda m: m["architecture"].update(hidden_dims=[4000, 4000]), r"'architecture' .* holds only"),
    (lambda m: m["architecture"].update(dim=10**6), r"'architecture.dim' .* from 1 to"),
    (lambda m: m["architecture"].update(dim="3"), r"'architecture.dim' .* whole number"),
    (lambda m: m["solver"].update(n_steps=10**7), r"'solver' .* n_steps must be a whole number from 1 to 1000"),
    (lambda m: m["solver"].update(max_nfe=10**12), r"'solver' .* max_nfe"),
    (lambda m: m["solver"].update(method="euler", rtol="x"), r"'solver' .* rtol"),
    (lambda m: m["solver"].update(evil=1), r"'solver' .* unknown key 'evil'"),
    (lambda m: m.update(checksums=None), r"'checksums' .* SHA-256"),
    (lambda m: m.update(checksums={WEIGHTS: 5}), r"'checksums' .* SHA-256"),
    (lambda m: m.update(seed=-1), r"'seed'"),
    (lambda m: m.update(sigma_start=float("nan")), r"'sigma_start'"),
    (lambda m: m.update(variant="gan"), r"'variant'"),
    (lambda m: m.update(env_id=7), r"'env_id'"),
    (lambda m: m.update(calibration={"low_quantile": 0.05}), r"'calibration'"),
])
def test_metadata_is_bounded_before_anything_is_built(trained, tmp_path, monkeypatch, change, message):
    """A 100000-wide network used to allocate 40 GB and 10^7 solver steps ran 21 s before any check."""
    import sb3_slil.flows.serialization as serialization

    path = _with_metadata(trained, tmp_path, change)

    def no_tensors(*args, **kwargs):
        raise AssertionError("tensors were made before the metadata was checked")

    monkeypatch.setattr(serialization, "load_safetensors", no_tensors)  # the flow is built after this
    with pytest.raises(FlowFileError, match=message) as info:
        DCNF.load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_solver_config_is_bounded():
    with pytest.raises(ValueError, match="n_steps must be a whole number from 1 to 1000"):
        SolverConfig("rk4", n_steps=10**7)
    with pytest.raises(ValueError, match="n_steps"):
        SolverConfig("rk4", n_steps=True)


def test_env_id_is_saved_and_loaded(trained, tmp_path):
    flow = DCNF(3, hidden_dims=(4,), device="cpu", env_id="Hopper-v4")
    flow.save(tmp_path / "a.zip")
    assert DCNF.load(tmp_path / "a.zip").env_id == "Hopper-v4"
    trained.save(tmp_path / "b.zip")
    assert DCNF.load(tmp_path / "b.zip").env_id is None
    # flows saved before the env_id key existed named their task among their other fields
    older = _with_metadata(trained, tmp_path, lambda m: m.update(env_id=None, extra={"env_id": "Walker2d-v4"}))
    assert DCNF.load(older).env_id == "Walker2d-v4"


def test_log_prob_takes_lists_and_refuses_wrong_shapes_in_one_line(trained):
    assert trained.log_prob([[1.0, 0.0, 0.0]]).shape == (1,)
    with pytest.raises(SLILInputError, match=r"states have shape \(1, 2\), this flow expects \(n, 3\)"):
        trained.log_prob([[1.0, 2.0]])
    with pytest.raises(SLILInputError, match="states are not an array of numbers"):
        trained.log_prob([[1.0, 2.0, 3.0], [1.0]])


@pytest.mark.parametrize("kwargs, message", [
    (dict(n_iterations=0), "n_iterations must be a whole number >= 1"),
    (dict(batch_size=0), "batch_size"), (dict(learning_rate=-1.0), "learning_rate"),
    (dict(validation_fraction=1.0), "validation_fraction"),
])
def test_fit_refuses_bad_arguments(kwargs, message):
    with pytest.raises(SLILInputError, match=message):
        DCNF(3, hidden_dims=(4,), device="cpu").fit(_ring(50), progress_bar=False, **kwargs)


def test_validation_holds_out_whole_trajectories(monkeypatch):
    """Neighbouring states of one trajectory used to sit on both sides of the split."""
    states = _ring(400)
    groups = np.repeat(np.arange(20), 20)
    seen = {}
    original = DCNF.calibrate

    def spy(self, expert_states, *args, **kwargs):
        seen["train"] = np.asarray(expert_states)
        return original(self, expert_states, *args, **kwargs)

    monkeypatch.setattr(DCNF, "calibrate", spy)
    flow = DCNF(3, hidden_dims=(4,), device="cpu").fit(states, n_iterations=2, progress_bar=False, groups=groups)
    assert flow.training_summary["validation_split"] == "trajectory"
    assert flow.training_summary["n_validation"] == 40  # two whole trajectories: 10% of 400 states
    train_rows = {tuple(row) for row in seen["train"]}
    held_groups = {g for g, row in zip(groups, states, strict=True) if tuple(row) not in train_rows}
    assert len(held_groups) == 2
    assert all(tuple(row) not in train_rows for g, row in zip(groups, states, strict=True) if g in held_groups)
    bare = DCNF(3, hidden_dims=(4,), device="cpu").fit(states, n_iterations=2, progress_bar=False)
    assert bare.training_summary["validation_split"] == "state"
    with pytest.raises(SLILInputError, match=r"groups has shape \(3,\)"):
        DCNF(3, hidden_dims=(4,), device="cpu").fit(states, n_iterations=2, progress_bar=False, groups=[0, 1, 2])
    with pytest.warns(UserWarning, match="single trajectory"):
        DCNF(3, hidden_dims=(4,), device="cpu").fit(states, n_iterations=2, progress_bar=False,
                                                     groups=np.zeros(400))


def test_evaluate_flow_equals_the_metrics_one_by_one():
    """evaluate_flow gives exactly what the benchmarks computed by hand, each metric on its own."""
    from imitation.data.types import Trajectory

    from sb3_slil import metrics

    flow = DCNF(3, hidden_dims=(8,), seed=0, device="cpu").fit(_ring(300), n_iterations=3, batch_size=64,
                                                                progress_bar=False)
    test = _ring(250, seed=1).astype(np.float32)
    result = metrics.evaluate_flow(flow, test, n_points=100, seed=2, marginal_points=200)
    assert list(result) == ["test_states", "emd_points", "marginal_points", *metrics.FLOW_METRICS]
    by_hand = {
        "test_states": 250, "emd_points": 100, "marginal_points": 200,
        "test_log_prob": metrics.test_log_likelihood(flow, test),
        "latent_w1_sum": metrics.latent_marginal_w1_sum(flow, test, 100, seed=2),
        "latent_w1_sum_floor": metrics.marginal_w1_sum_floor(3, 100),
        "latent_emd": metrics.latent_emd(flow, test, 100, seed=2),
        "gaussian_emd_floor": metrics.gaussian_emd_floor(3, 100),
        "marginal_latent_emd": metrics.marginal_latent_emd(flow, test, 200, seed=2),
    }
    assert result == by_hand
    # trajectories: their states, final observations included (as the benchmarks stacked them)
    trajectories = [Trajectory(obs=test[:100], acts=np.zeros(99), infos=None, terminal=True),
                    Trajectory(obs=test[100:], acts=np.zeros(149), infos=None, terminal=True)]
    assert metrics.evaluate_flow(flow, trajectories, n_points=100, seed=2, marginal_points=200) == by_hand
    assert metrics.evaluate_flow(flow, test, 100, 2, 200, metrics=["latent_emd"]) == {
        "test_states": 250, "emd_points": 100, "marginal_points": 200, "latent_emd": by_hand["latent_emd"]}
    with pytest.raises(ValueError, match="unknown flow metric"):
        metrics.evaluate_flow(flow, test, metrics=["latent_emdd"])
    with pytest.raises(SLILInputError, match="the flow is for 3-dimensional states"):
        metrics.evaluate_flow(flow, test[:, :2])



def test_a_killed_fit_resumes_from_its_checkpoint_bit_for_bit(tmp_path, kill_at):
    states = np.random.default_rng(0).normal(size=(300, 3)).astype(np.float32)
    groups = np.repeat(np.arange(6), 50)
    kwargs = dict(n_iterations=20, batch_size=64, eval_every=5, progress_bar=False, groups=groups)
    small = dict(hidden_dims=(16,), seed=3, device="cpu")
    whole = DCNF(3, **small).fit(states, **kwargs)
    checkpoint = tmp_path / "fit.pt"
    with pytest.raises(KeyboardInterrupt):  # killed at iteration 15's log, after iteration 10's checkpoint
        DCNF(3, **small).fit(states, checkpoint_path=checkpoint, logger=kill_at(15), **kwargs)
    assert checkpoint.is_file()
    resumed = DCNF(3, **small).fit(states, checkpoint_path=checkpoint, **kwargs)
    assert resumed.training_summary["resumed_at_iteration"] == 10
    assert not checkpoint.exists()  # a finished fit leaves no checkpoint to resume from
    for key, value in whole.func.state_dict().items():
        assert torch.equal(value, resumed.func.state_dict()[key]), key
    assert resumed.history == whole.history
    assert resumed.calibration == whole.calibration


def test_a_checkpoint_of_another_fit_is_refused(tmp_path, kill_at):
    states = np.random.default_rng(0).normal(size=(200, 2)).astype(np.float32)
    checkpoint = tmp_path / "fit.pt"
    with pytest.raises(KeyboardInterrupt):
        DCNF(2, hidden_dims=(8,), device="cpu").fit(states, n_iterations=20, eval_every=5, progress_bar=False,
                                                     checkpoint_path=checkpoint, logger=kill_at(10))
    with pytest.raises(SLILInputError, match=r"fit\.pt: a checkpoint of another fit \(learning_rate"):
        DCNF(2, hidden_dims=(8,), device="cpu").fit(states, n_iterations=20, eval_every=5, progress_bar=False,
                                                     checkpoint_path=checkpoint, learning_rate=5e-4)
    checkpoint.write_bytes(b"not a checkpoint")
    with pytest.raises(SLILInputError, match="fit.pt: not a DCNF fit checkpoint"):
        DCNF(2, hidden_dims=(8,), device="cpu").fit(states, n_iterations=20, progress_bar=False,
                                                     checkpoint_path=checkpoint)
