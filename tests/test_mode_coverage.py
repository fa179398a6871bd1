"""Mode coverage (issue 29): the mode and EMD measures on hand-made states with known answers, the experiment's
rows and figures from made-up episodes, its grid as ``--dry-run`` lists it, and one tiny real cell."""

import csv
import json

import numpy as np
import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner.experiments import mode_coverage as mc
from sb3_slil.common.errors import SLILInputError
from sb3_slil.metrics import (
    emd_references,
    episode_mode_summary,
    mode_coordinates,
    mode_emd,
    nearest_target,
    reacher_targets,
    total_variation,
)

PACKAGE = {"SB3_SLIL_SWEEP_PACKAGE": "test-package"}


# --- measures ------------------------------------------------------------------------------------------------


def test_emd_between_two_point_masses_is_their_distance():
    a, b = np.zeros((40, 2)), np.tile([3.0, 4.0], (40, 1))
    assert mode_emd(a, b) == pytest.approx(5.0)
    assert mode_emd(np.zeros((30, 1)), np.full((70, 1), -2.5)) == pytest.approx(2.5)  # unequal sizes, 1-D


def test_emd_of_a_shifted_copy_is_the_shift():
    rng = np.random.default_rng(0)
    cloud = rng.normal(size=(300, 2))
    assert mode_emd(cloud, cloud + [0.3, -0.4]) == pytest.approx(0.5, abs=1e-9)
    velocities = rng.normal(size=(500, 1))
    assert mode_emd(velocities, velocities + 1.7) == pytest.approx(1.7, abs=1e-9)


def test_emd_subsamples_both_sides_to_one_size_with_a_seeded_rng():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(900, 2)), rng.normal(size=(400, 2))
    assert mode_emd(a, b, n_points=200, seed=3) == mode_emd(a, b, n_points=200, seed=3)
    assert mode_emd(a, b, n_points=200, seed=3) != mode_emd(a, b, n_points=200, seed=4)
    with pytest.raises(ValueError):
        mode_emd(np.zeros((0, 2)), b)


def test_two_samples_of_one_distribution_sit_at_the_floor_and_a_random_policy_at_the_ceiling():
    rng = np.random.default_rng(2)
    expert, again, learner = (rng.normal(size=(800, 2)) for _ in range(3))
    random = rng.uniform(-6, 6, size=(800, 2))
    references = emd_references(expert, again, random)
    assert references["emd_floor"] < 0.2
    assert mode_emd(learner, expert) == pytest.approx(references["emd_floor"], rel=0.3)
    assert references["emd_ceiling"] > 10 * references["emd_floor"]
    assert mode_emd(learner + [1.0, 0.0], expert) > 5 * references["emd_floor"]


def test_total_variation_of_known_vectors():
    assert total_variation([0.5, 0.5], [1.0, 0.0]) == pytest.approx(0.5)
    assert total_variation([0.25] * 4, [1, 0, 0, 0]) == pytest.approx(0.75)
    assert total_variation([0.2, 0.3, 0.5], [0.2, 0.3, 0.5]) == 0.0
    # frequencies summing to less than one: the rest is "no mode", one more outcome
    assert total_variation([0.5, 0.0], [0.0, 0.5]) == pytest.approx(0.5)
    assert total_variation([1.0, 0.0], [0.0, 0.0]) == pytest.approx(1.0)
    assert total_variation([0.4, 0.4], [0.5, 0.5]) == pytest.approx(0.2)
    with pytest.raises(ValueError):
        total_variation([0.5, 0.5], [1.0])
    with pytest.raises(ValueError):
        total_variation([0.7, 0.7], [1.0, 0.0])


def test_mode_coordinates_are_the_fingertip_and_the_x_velocity():
    reacher = np.arange(16.0).reshape(2, 8)
    np.testing.assert_array_equal(mode_coordinates("sb3_slil/Reacher4-v0", reacher), [[6, 7], [14, 15]])
    cheetah = np.arange(17.0)
    np.testing.assert_array_equal(mode_coordinates("sb3_slil/HalfCheetah2-v0", cheetah), [[8.0]])
    with pytest.raises(SLILInputError, match="8 entries"):
        mode_coordinates("sb3_slil/Reacher2-v0", np.zeros((3, 17)))
    with pytest.raises(SLILInputError, match="no mode coordinates"):
        mode_coordinates("Hopper-v4", np.zeros((3, 11)))


def test_mode_coordinates_match_the_envs_own_fingertip_and_velocity():
    import gymnasium as gym

    env = gym.make("sb3_slil/Reacher4-v0")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    np.testing.assert_allclose(mode_coordinates("sb3_slil/Reacher4-v0", obs)[0],
                               env.unwrapped.get_body_com("fingertip")[:2])
    env.close()
    env = gym.make("sb3_slil/HalfCheetah2-v0")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    assert mode_coordinates("sb3_slil/HalfCheetah2-v0", obs)[0, 0] == pytest.approx(env.unwrapped.data.qvel[0])
    env.close()


def _reacher_obs(fingertips):
    obs = np.zeros((len(fingertips), 8))
    obs[:, 6:] = fingertips
    return obs


def test_reacher_modes_nearest_target_and_the_5_cm_variant():
    task = "sb3_slil/Reacher4-v0"
    targets = reacher_targets(task)
    # two episodes at target 0, one 3 cm from target 1, one 8 cm from target 3 (nearest, but not within 5 cm)
    ends = np.stack([targets[0], targets[0] + [0.01, 0.0], targets[1] + [0.0, 0.03],
                     targets[3] * (1 - 0.08 / np.linalg.norm(targets[3]))])
    index, distance = nearest_target(task, ends)
    np.testing.assert_array_equal(index, [0, 0, 1, 3])
    np.testing.assert_allclose(distance, [0.0, 0.01, 0.03, 0.08], atol=1e-12)
    summary = episode_mode_summary(task, index, _reacher_obs(ends))
    np.testing.assert_allclose(summary["mode_frequencies"], [0.5, 0.25, 0.0, 0.25])
    np.testing.assert_allclose(summary["near_mode_frequencies"], [0.5, 0.25, 0.0, 0.0])
    assert summary["near_target"] == pytest.approx(0.75)
    assert summary["final_distance"] == pytest.approx(0.03)


def test_half_cheetah_modes_come_from_the_envs_sign_of_mean_velocity():
    summary = episode_mode_summary("sb3_slil/HalfCheetah2-v0", [0, 0, 0, 1])
    np.testing.assert_allclose(summary["mode_frequencies"], [0.75, 0.25])
    assert "near_target" not in summary


# --- rows and figures from made-up episodes (no training) ----------------------------------------------------


def _played(task, modes, rng, length=10):
    """Episodes as :func:`mode_coverage.play` returns them: ending at target ``modes[e]`` (Reacher) or running
    forward / backward (HalfCheetah2)."""
    n = len(modes)
    if task.startswith("sb3_slil/Reacher"):
        ends = reacher_targets(task)[modes] + rng.normal(scale=0.01, size=(n, 2))
        finals = _reacher_obs(ends)
        visited = np.concatenate([np.linspace([0.21, 0.0], end, length + 1) for end in ends])
    else:
        speeds = np.where(np.asarray(modes) == 0, 3.0, -2.0)
        finals = np.zeros((n, 17))
        finals[:, 8] = speeds
        visited = np.concatenate([s + rng.normal(scale=0.5, size=(length + 1, 1)) for s in speeds])
    return {"returns": rng.normal(size=n), "lengths": np.full(n, length), "final_modes": list(modes),
            "final_observations": finals, "visited": visited}


def _fake_rows(rng):
    rows = []
    for task, n_modes in ((mc.REACHER4, 4), (mc.REACHER2, 2), (mc.CHEETAH2, 2)):
        reference_played = _played(task, np.arange(12) % n_modes, rng)
        reference = {"seeds": [7, 8], "played": reference_played, "summary": mc._summary(task, reference_played)}
        demos = mc._summary(task, _played(task, np.arange(4) % n_modes, rng))
        for seed in (0, 1):
            methods = (("expert", "", np.arange(12) % n_modes), ("bc", "25", np.zeros(12, int)),
                       ("slil", "25", np.arange(12) % 2))
            for method, n_demos, modes in methods:
                for evaluation in mc.EVALUATIONS:
                    row = mc.evaluation_row(task, evaluation, _played(task, modes, rng), [1, 2], reference,
                                            None if method == "expert" else demos, 0, seed)
                    if method == "expert":
                        row.update(emd_floor=0.01, emd_ceiling=0.2)
                    rows.append({k: str(v) for k, v in {
                        "task": task, "method": method, "n_demonstrations": n_demos, "seed": seed,
                        "overrides": "{}", "package": "p1", "date": "2024-01-01T00:00:00", **row}.items()})
    return rows


def test_rows_carry_the_measures_and_the_figures_are_drawn_from_them(tmp_path):
    rows = _fake_rows(np.random.default_rng(0))
    bc = next(r for r in rows if r["task"] == "sb3_slil/Reacher4-v0" and r["method"] == "bc")
    assert json.loads(bc["mode_frequencies"]) == [1.0, 0.0, 0.0, 0.0]
    assert float(bc["tv_expert"]) == pytest.approx(0.75) and float(bc["tv_demonstrations"]) == pytest.approx(0.75)
    assert len(json.loads(bc["final_coordinates"])) == 12
    cheetah = next(r for r in rows if r["task"] == "sb3_slil/HalfCheetah2-v0" and r["method"] == "bc")
    assert len(json.loads(cheetah["visited_sample"])) == 12 * 11
    assert json.loads(cheetah["final_coordinates"])[0] == pytest.approx(3.0, abs=0.5)  # per-episode mean speed
    curve = {**rows[0], "evaluation": "curve"}  # learning-curve rows are left out of the report
    mc.report(rows + [curve], tmp_path)
    for name in mc.FIGURES.values():
        assert (tmp_path / name).stat().st_size > 5_000
    text = (tmp_path / "RESULTS.md").read_text()
    assert "<!-- mode_coverage:start -->" in text and "<!-- mode_coverage:end -->" in text
    # the summary table: 3 tasks x (expert, bc, slil) x 2 modes; every cell: that x 2 seeds
    assert text.count("| sb3_slil/") == 3 * 3 * 2 + 3 * 3 * 2 * 2
    assert "0.010 / 0.200" in text  # the floor and ceiling from the expert's rows


def test_fig8_has_one_legend_beside_its_panels_not_one_over_each(tmp_path, monkeypatch):
    # a legend inside each panel covered its points (session 29): one figure legend, each name once
    import matplotlib.figure

    saved = []
    real_savefig = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *args, **kwargs: (saved.append(fig), real_savefig(fig, *args, **kwargs)))
    assert mc.plot_emd_return(_fake_rows(np.random.default_rng(0)), tmp_path / "emd.png")
    fig = saved[-1]
    assert all(ax.get_legend() is None for ax in fig.axes)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["expert", "slil", "bc", "EMD floor", "EMD ceiling"]
    assert "(2 seeds)" in fig.axes[0].get_title()


def test_report_draws_with_a_single_seed_and_coincident_points(tmp_path):
    rows = [r for r in _fake_rows(np.random.default_rng(1)) if r["seed"] == "0"]
    for r in rows:  # a deterministic policy that ends every episode at one spot: a singular KDE
        if r["method"] == "bc" and r["task"].startswith("sb3_slil/Reacher"):
            r["final_coordinates"] = json.dumps([[0.1, 0.1]] * 12)
    mc.report(rows, tmp_path)
    assert all((tmp_path / name).is_file() for name in mc.FIGURES.values())


# --- the grid ------------------------------------------------------------------------------------------------


def test_dry_run_lists_the_grid_with_a_cpu_estimate(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SB3_SLIL_SWEEP_PACKAGE", "test-package")
    assert sweep.main(["mode_coverage", "--dry-run", "--results-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    listed = [line.split()[-1] for line in out[:-1]]
    # 7 methods x 3 seeds: Reacher2 at 25 demonstrations, Reacher4 at 25 and 4, HalfCheetah2 at 25; + the expert
    # once per task and seed; + 2 mixture variants on each of those 4 task/demonstration settings x 3 seeds;
    # + 3 term variants on the 2 Reacher tasks at 25 demonstrations x 3 seeds
    assert len(listed) == 7 * 3 * (1 + 2 + 1) + 3 * 3 + 2 * 3 * 4 + 3 * 2 * 3 == 135
    assert out[-1].startswith("135 cells: 0 done, 135 pending, about ") and "CPU-hours" in out[-1]
    variants = mc.mixture_cells() + mc.term_cells()
    grid = [c for c in mc.grid() if c not in variants]  # the baselines' grid, the variants below
    assert [c.id for c in mc.grid()] == listed
    count = lambda **kv: sum(all(getattr(c, k) == v for k, v in kv.items()) for c in grid)  # noqa: E731
    assert count(task=mc.REACHER2) == 21 + 3 and count(task=mc.REACHER4) == 42 + 3
    assert count(task=mc.CHEETAH2) == 21 + 3 and count(method="expert") == 9
    assert count(task=mc.REACHER4, n_demonstrations=4) == 21
    for method in mc.METHODS:
        assert count(method=method) == 12
    assert {c.timesteps for c in grid if c.method not in ("bc", "expert") and c.task != mc.CHEETAH2} == {200_000}
    assert {c.timesteps for c in grid if c.method not in ("bc", "expert") and c.task == mc.CHEETAH2} == {1_000_000}
    assert {c.timesteps for c in grid if c.method in ("bc", "expert")} == {0}
    # no overrides but the demo batch of GAIL's cells whose demonstrations are too few for its default
    assert all(not c.overrides or c.kwargs == {"demo_batch_size": 128} for c in grid)
    assert grid[0].method == "expert"
    assert mc.grid()[-42:] == mc.mixture_cells() + mc.term_cells()
    # every cell costs something, a 1M-step cell more than a 200k one
    assert mc.budget(grid[-1]) > mc.budget(grid[10]) > mc.budget(grid[0]) > 0


def test_mixture_variants_are_named_by_their_overrides():
    cells = mc.mixture_cells()
    assert len(cells) == 2 * 3 * 4
    slil = next(c for c in cells if c.method == "slil")
    assert slil.kwargs == {"policy": "MixtureMlpPolicy", "policy_kwargs": {"n_components": 4}}
    assert mc.variant_of({"method": "slil", "overrides": json.dumps(slil.kwargs)}) == "slil_mixture"
    assert mc.variant_of({"method": "slil", "overrides": "{}"}) == "slil"
    assert not {c.id for c in cells} & {c.id for c in mc.grid() if not c.overrides}
    # --only variant= selects by that name: the mixture cells, or the plain method without them
    experiment, slil_cells = mc.EXPERIMENTS[0], [c for c in cells if c.method == "slil"]
    assert sweep._select(mc.grid(), ["variant=slil_mixture"], experiment) == slil_cells
    assert all(not c.overrides for c in sweep._select(mc.grid(), ["variant=slil"], experiment))
    assert len(sweep._select(mc.grid(), ["method=slil"], experiment)) == 12 + 12 + 12  # + its 2 term variants


def test_term_variants_turn_one_term_off_on_reacher():
    cells = mc.term_cells()
    assert len(cells) == 3 * 2 * 3 and len({c.id for c in cells}) == len(cells)
    assert {(c.task, c.n_demonstrations) for c in cells} == {(mc.REACHER2, 25), (mc.REACHER4, 25)}
    assert {c.timesteps for c in cells} == {200_000}
    named = {mc.variant_of({"method": c.method, "overrides": json.dumps(c.kwargs)}) for c in cells}
    assert named == {"slil_bc_only", "slil_density_only", "dril_no_bc"}
    # SLIL's variants are its ablation table's learners, so they train exactly what the ablation does
    from sb3_slil.slil.slil import ABLATIONS

    assert mc.TERM_VARIANTS["slil_bc_only"][1] == ABLATIONS["bc_only"]
    assert mc.TERM_VARIANTS["slil_density_only"][1] == ABLATIONS["density_only"]
    assert mc.variant_of({"method": "dril", "overrides": json.dumps({"bc_coef": 0.0})}) == "dril_no_bc"
    assert mc.variant_of({"method": "dril", "overrides": "{}"}) == "dril"
    # none of them is a baseline's or a mixture's cell, and --only variant= picks them alone
    assert not {c.id for c in cells} & {c.id for c in mc.grid() if c not in cells}
    experiment = mc.EXPERIMENTS[0]
    picked = sweep._select(mc.grid(), ["variant=dril_no_bc", "task=sb3_slil/Reacher2-v0"], experiment)
    assert [c.seed for c in picked] == [0, 1, 2] and all(c.kwargs == {"bc_coef": 0.0} for c in picked)


def test_overrides_the_cell_sets_itself_are_refused():
    with pytest.raises(ValueError):
        mc.check_override("seed", 3)
    with pytest.raises(ValueError):
        mc.check_override("eval_episodes", 1)
    mc.check_override("eval_episodes", 5)
    mc.check_override("n_epochs", 2)


# --- one tiny real cell through the runner -------------------------------------------------------------------


def test_a_tiny_bc_cell_and_the_expert_run_through_the_sweep_and_draw(tmp_path, monkeypatch):
    for key, value in {**PACKAGE, "SB3_SLIL_CACHE": str(tmp_path / "cache")}.items():
        monkeypatch.setenv(key, value)
    results = tmp_path / "results"
    status = sweep.main(["mode_coverage", "--only", "task=sb3_slil/Reacher4-v0", "--only", "variant=bc,expert",
                         "--only", "n_demonstrations=4,all", "--only", "seed=0", "--set", "n_epochs=2",
                         "--set", "eval_episodes=5", "--workers", "1", "--results-dir", str(results),
                         "--no-progress"])
    assert status == 0
    with open(results / "mode_coverage.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert sorted((r["method"], r["evaluation"]) for r in rows) == [
        ("bc", "deterministic"), ("bc", "stochastic"), ("expert", "deterministic"), ("expert", "stochastic")]
    for r in rows:
        assert r["eval_episodes"] == "5" and int(r["eval_seeds"].split("-")[0]) >= 1_000_000
        assert len(json.loads(r["mode_frequencies"])) == 4 and len(json.loads(r["final_coordinates"])) == 5
        assert float(r["emd_to_expert"]) >= 0 and 0 <= float(r["tv_expert"]) <= 1
    bc = next(r for r in rows if r["method"] == "bc")
    assert r["reference_seeds"] == bc["reference_seeds"] and r["eval_seeds"] == bc["eval_seeds"]
    expert = next(r for r in rows if r["method"] == "expert" and r["evaluation"] == "deterministic")
    assert float(expert["emd_floor"]) == pytest.approx(float(expert["emd_to_expert"]))
    assert float(expert["scaled_return"]) > 0.9
    assert all((results / name).is_file() for name in (mc.FIGURES["reacher"], mc.FIGURES["emd"]))
    assert "mode_coverage:start" in (results / "RESULTS.md").read_text()


def test_mixture_components_reads_weights_and_means_at_the_start_states():
    """benchmarks/mixture_components.py: weights sorted and summing to 1, one per component; spread from the
    component means at the reset states of the given seeds."""
    import numpy as np
    import torch as th
    from stable_baselines3 import PPO

    import mixture_components
    from sb3_slil.slil.policies import MixtureMlpPolicy

    ppo = PPO(MixtureMlpPolicy, mc.REACHER4, policy_kwargs={"n_components": 3, "net_arch": [8]}, seed=0,
              device="cpu")
    with th.no_grad():  # make component 0 dominant everywhere: its logit bias far above the others
        ppo.policy.action_net.logits.bias.copy_(th.tensor([10.0, 0.0, 0.0]))
    summary = mixture_components.component_summary(ppo, mc.REACHER4, [5, 6, 7])
    weights = [float(w) for w in summary["weights"].split()]
    assert summary["states"] == 3 and len(weights) == 3 and weights == sorted(weights, reverse=True)
    assert np.isclose(sum(weights), 1.0, atol=0.02) and weights[0] > 0.99 and summary["active"] == 1
    assert summary["spread"] > 0 and summary["std"] == pytest.approx(1.0, abs=0.01)  # log_std_init 0


def test_gail_cells_with_too_few_expert_transitions_get_a_demo_batch_they_hold():
    """4 Reacher4 demonstrations hold 200 transitions, fewer than GAIL's default demo batch of 512 (the cell
    failed with that); those cells ask for 128, every other cell keeps the default."""
    gail = [c for c in mc.grid() if c.method == "gail"]
    small = [c for c in gail if c.n_demonstrations * mc.horizon(c.task) < mc.GAIL_DEMO_BATCH]
    assert small and all(c.task == mc.REACHER4 and c.n_demonstrations == 4 for c in small)
    assert all(c.kwargs == {"demo_batch_size": 128} for c in small)
    assert all("demo_batch_size" not in c.kwargs for c in gail if c not in small)
    from sb3_slil.experts.demonstrations import load_demonstrations

    held = sum(len(t.acts) for t in load_demonstrations(mc.REACHER4, n=4))
    assert 128 <= held < 512


@pytest.mark.parametrize("spread", ["coincident", "on a line"])
def test_fig1_density_shows_tight_or_collinear_end_points(spread):
    # A deterministic policy ends every episode at one point, and Reacher2's end points lie on the diagonal
    # between its targets: a kernel scaled by the points' covariance (gaussian_kde) is then thinner than a grid
    # cell and the panel showed nothing.  The fixed kernel must put a visible blob at each cluster.
    rng = np.random.default_rng(0)
    at = np.array([[0.1, 0.1], [-0.1, -0.1]])
    if spread == "coincident":
        points = np.repeat(at[:1], 150, axis=0)
    else:
        points = at[rng.integers(0, 2, 150)] + rng.normal(0, 1e-4, (150, 1)) * np.array([[1.0, 1.0]])
    centres, density = mc.end_point_density(points, extent=0.23, bins=80)
    assert density.shape == (80, 80) and np.isclose(density.sum(), 1.0)
    cell = centres[1] - centres[0]
    for x, y in at[: 1 if spread == "coincident" else 2]:
        i, j = np.argmin(abs(centres - y)), np.argmin(abs(centres - x))  # density is indexed [y, x]
        blob = density[i - 3:i + 4, j - 3:j + 4]  # ±3 cells, about ±0.017 m: inside the 0.02 m kernel
        assert (blob > 0.05 * density.max()).sum() >= 25, f"blob at {(x, y)} narrower than the kernel"
        assert abs(centres[np.unravel_index(blob.argmax(), blob.shape)[0] + i - 3] - y) <= cell
    far = density[np.abs(centres) < 0.03][:, np.abs(centres) < 0.03]  # the panel's middle, 0.1 m from both
    assert far.max() < 1e-3 * density.max()


def test_fig1_density_is_empty_when_every_point_is_off_the_panel():
    _, density = mc.end_point_density(np.array([[1.0, 1.0], [2.0, -2.0]]), extent=0.23, bins=20)
    assert not density.any()


def test_every_reported_name_has_a_look_of_its_own():
    looks = [tuple(sorted(mc.plot_style(name).items())) for name in mc.ORDER]
    assert len(set(looks)) == len(mc.ORDER)  # more names than matplotlib's 10 colours, none drawn alike
    # and none shares a colour: a marker alone (at 5 points) did not tell slil_density_only from slil
    assert len({mc.plot_style(name)["color"] for name in mc.ORDER}) == len(mc.ORDER)
    assert mc.plot_style(mc.EXPERT)["color"] == "black"
