"""Does the density reward rank states the way the task does?  (density-reward issue, item 2)

For each task, the bundled expert is rolled out with Gaussian noise of growing scale added to its actions —
the states a learner near the expert visits — and every state reached is scored by the flow under each reward
mode.  Reported per noise level: the median fingertip distance (Reacher) or episode length (locomotion), the
median reward, the median calibrated log-density u (0 at the expert's 5% quantile, 1 at its median), and the
Spearman rank correlation between the density reward and the task's progress at the same steps: minus the
fingertip's distance to the nearest target (Reacher), the forward velocity (locomotion).  The env's reward
itself would mislead here: its control cost grows with the injected noise.  A reward that is to pull a learner
back to the expert should be high where the task progresses; a correlation near 0 means the learner gets no
direction from it.

    python benchmarks/reward_landscape.py [--env ID ...] [--episodes 20] [--noise 0 0.05 0.1 0.3 1]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from runner.provenance import code_version
from runner.reporting import RESULTS_DIR, append_row, read_rows, write_section

CSV = RESULTS_DIR / "reward_landscape.csv"
TASKS = ("Walker2d-v4", "Hopper-v4", "sb3_slil/Reacher4-v0")
SEED = 20_000  # env seeds of these rollouts: none of the demonstrations' or training runs'


def measure(env_id: str, noise: float, episodes: int) -> dict:
    import gymnasium as gym
    from scipy.stats import spearmanr

    from sb3_slil.experts import load_expert
    from sb3_slil.flows import load_pretrained
    from sb3_slil.rewards import REWARD_MODES, DensityReward

    flow = load_pretrained(env_id, device="cpu")
    rewards = {mode: DensityReward(flow, mode) for mode in REWARD_MODES}
    expert = load_expert(env_id, seed=SEED)
    env = gym.make(env_id)
    targets = getattr(env.unwrapped, "targets", None)
    rng = np.random.default_rng(SEED)
    states, env_rewards, lengths, distances = [], [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=SEED + episode)
        state, done, length = None, False, 0
        while not done:
            action, state = expert.predict(obs[None], state=state, episode_start=np.array([length == 0]),
                                           deterministic=True)
            action = np.clip(action[0] + noise * rng.normal(size=action[0].shape), env.action_space.low,
                             env.action_space.high)
            obs, reward, terminated, truncated, info = env.step(action)
            states.append(obs)
            env_rewards.append(info["reward_dist"] if "reward_dist" in info else info["x_velocity"])
            length, done = length + 1, terminated or truncated
            if targets is not None:
                distances.append(float(np.min(np.linalg.norm(np.asarray(targets) - obs[-2:], axis=1))))
        lengths.append(length)
    states = np.asarray(states, dtype=np.float32)
    log_prob = flow.log_prob(states)
    calibration = flow.calibration
    u = (log_prob - calibration["log_prob_low"]) / (calibration["log_prob_median"] - calibration["log_prob_low"])
    row = {"env_id": env_id, "noise": noise, "episodes": episodes, "states": len(states),
           "mean_length": round(float(np.mean(lengths)), 1), "median_u": round(float(np.median(u)), 2),
           "u_p5": round(float(np.percentile(u, 5)), 2)}
    if distances:
        row["median_distance_cm"] = round(100 * float(np.median(distances)), 2)
    for mode, reward in rewards.items():
        scored = reward(states)
        row[f"{mode}_median"] = round(float(np.median(scored)), 3)
        row[f"{mode}_spearman"] = round(float(spearmanr(scored, env_rewards)[0]), 3)
        row[f"{mode}_at_floor"] = round(float(np.mean(scored <= reward.floor + 1e-6)), 3)
    row["package"] = code_version()["package"]
    return row


def report() -> None:
    rows = read_rows(CSV)
    lines = ["| task | action noise | mean episode length | median distance (cm) | median u | u, 5% | "
             "Spearman with the task's progress: soft / calibrated / raw | "
             "share at the floor: soft / calibrated |",
             "|---|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        lines.append(f"| {r['env_id']} | {r['noise']} | {r['mean_length']} | {r.get('median_distance_cm') or '—'} "
                     f"| {r['median_u']} | {r['u_p5']} | {r['soft_spearman']} / {r['calibrated_spearman']} / "
                     f"{r['raw_spearman']} | {r['soft_at_floor']} / {r['calibrated_at_floor']} |")
    lines += ["", "The bundled expert with N(0, noise²) added to each action (actions lie in [-1, 1]); every "
              "state reached is scored by the bundled flow. u = (log P_E(s) − q_low) / (q_median − q_low) in the "
              "expert's own quantiles. Spearman: rank correlation, over all steps, of the density reward with the "
              "task's progress at the same step (Reacher: minus the distance to the nearest target; locomotion: "
              "forward velocity). The rows were made by `python benchmarks/reward_landscape.py`, package(s) "
              + ", ".join(f"`{p}`" for p in sorted({r["package"] for r in rows}))
              + " (`7c2c91b`: the soft reward's floor was −10 then, so its medians differ from today's f = −3; "
              "its ranking, and so its correlation, is the same except where states reach the floor). Raw rows: "
              "`benchmarks/results/reward_landscape.csv`."]
    write_section("reward_landscape", "Density reward against the task's reward near the expert "
                  "(density-reward issue)", lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.3, 1.0])
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if not args.report_only:
        done = {(r["env_id"], float(r["noise"]), r["package"]) for r in read_rows(CSV)}
        for env_id in args.env or TASKS:
            for noise in args.noise:
                if (env_id, noise, code_version()["package"]) not in done:
                    row = measure(env_id, noise, args.episodes)
                    print(row, flush=True)
                    append_row(CSV, row)
    report()


if __name__ == "__main__":
    main()
