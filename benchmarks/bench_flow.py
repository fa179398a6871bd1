"""Flow scoring speed (DCNF issue, "Speed"): exact ``log_prob`` throughput of the bundled Walker2d-v4 flow.

At batch 1, 64 and 2048 it times the flow's own solver (fixed-grid RK4, exact trace) and a reference solve
(dopri5, rtol = atol = 1e-8) on held-out expert states, in the same run, and reports states/s, their ratio and
the mean absolute difference in log-density.  It also times the same fixed-grid solve with the trace taken by d
backward passes (``autograd``), the straightforward way, to show what the Jacobian-carrying trace buys.

    python benchmarks/bench_flow.py [--env Walker2d-v4] [--threads 2] [--seconds 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from runner.provenance import command_line
from runner.reporting import RESULTS_DIR, append_row, write_section
from sb3_slil.experts.demonstrations import load_demonstrations
from sb3_slil.flows import SolverConfig, load_pretrained
from sb3_slil.metrics import trajectory_states

CSV = RESULTS_DIR / "bench_flow.csv"


def score(flow, chunk: np.ndarray, solver=None, divergence: str = "exact"):
    """log_prob with a chosen divergence (``DCNF.log_prob`` itself always takes the exact one)."""
    if divergence == "exact":
        return flow.log_prob(chunk, solver=solver)
    from sb3_slil.flows.cnf import standard_normal_log_prob

    flow.func.divergence = divergence
    try:
        z, trace = flow.cnf.integrate(flow._standardize(torch.as_tensor(chunk)), solver or flow.solver)
    finally:
        flow.func.divergence = "exact"
    return (standard_normal_log_prob(z) + trace).detach()


def throughput(flow, states: np.ndarray, batch: int, seconds: float, solver=None, divergence="exact") -> float:
    """States per second of scoring batches of ``batch`` states, timed for about ``seconds``."""
    chunks = [states[i:i + batch] for i in range(0, len(states) - batch + 1, batch)]
    score(flow, chunks[0], solver, divergence)  # warm-up
    done, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds or done == 0:
        score(flow, chunks[(done // batch) % len(chunks)], solver, divergence)
        done += batch
    return done / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Walker2d-v4")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    flow = load_pretrained(args.env, device="cpu")
    states = trajectory_states(load_demonstrations(args.env, "test"), include_last=True).astype(np.float32)
    states = states[np.random.default_rng(0).permutation(len(states))][:8192]
    reference = SolverConfig("dopri5", rtol=1e-8, atol=1e-8, max_nfe=100_000)

    fast_lp = flow.log_prob(states[:2048])
    ref_lp = flow.log_prob(states[:2048], solver=reference)
    ref_nfe = flow.last_nfe
    mae = float(np.abs(fast_lp - ref_lp).mean())
    max_err = float(np.abs(fast_lp - ref_lp).max())

    rows = []
    for batch in (1, 64, 2048):
        seconds = args.seconds
        fast = throughput(flow, states, batch, seconds)
        ref = throughput(flow, states, batch, seconds, solver=reference)
        naive = throughput(flow, states, batch, seconds, divergence="autograd") if batch > 1 else float("nan")
        row = {"env_id": args.env, "batch": batch, "threads": args.threads, "dim": flow.dim,
               "hidden_dims": " ".join(map(str, flow.hidden_dims)),
               "solver": f"{flow.solver.method}x{flow.solver.n_steps}", "nfe": 4 * flow.solver.n_steps,
               "fast_states_per_s": round(fast, 1), "reference_states_per_s": round(ref, 1),
               "reference_nfe": ref_nfe, "speedup_vs_reference": round(fast / ref, 2),
               "autograd_trace_states_per_s": round(naive, 1), "mae_nats": round(mae, 5),
               "max_abs_err_nats": round(max_err, 4), "command": command_line()}
        append_row(CSV, row)
        rows.append(row)
        print(row)

    summary = flow.training_summary
    lines = [
        f"Flow: bundled `{args.env}` DCNF, {flow.dim}-d states, one concat-squash hidden layer of "
        f"{flow.hidden_dims}, tanh; solver {flow.solver.method} with {flow.solver.n_steps} fixed steps "
        f"({4 * flow.solver.n_steps} evaluations), exact trace carried through the layers. Reference: dopri5, "
        f"rtol = atol = 1e-8 ({ref_nfe} evaluations for a batch of 2048). {args.threads} torch threads.",
        "",
        "| batch | fast (states/s) | reference (states/s) | speed-up | trace by d backward passes (states/s) |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['batch']} | {r['fast_states_per_s']:,.0f} | {r['reference_states_per_s']:,.0f} | "
                     f"{r['speedup_vs_reference']}× | "
                     f"{'—' if r['batch'] == 1 else format(r['autograd_trace_states_per_s'], ',.0f')} |")
    lines += [
        "",
        f"Agreement with the reference on 2048 held-out states: mean absolute error {mae:.4f} nats, largest "
        f"{max_err:.3f} nats (goal: under 0.05 mean).",
        f"Training wall time of this flow: {summary.get('wall_time_s', '?')} s for {summary.get('iterations')} "
        f"iterations of batch {summary.get('batch_size')} on {summary.get('torch_threads', '?')} thread(s).",
        f"Solver settings: `{dataclasses.asdict(flow.solver)}`. Raw rows: `benchmarks/results/bench_flow.csv`.",
    ]
    write_section("bench_flow", "Flow scoring speed (DCNF issue)", lines)


if __name__ == "__main__":
    main()
