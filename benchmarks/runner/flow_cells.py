"""The flow cell function of the density experiments: fit a flow through the library, then measure it with
``sb3_slil.metrics.evaluate_flow`` on held-out expert trajectories, into one row.

The fitted flow is saved in the cell's folder (``flow.zip``, then ``fit.json`` with the fit's wall time), so a
cell killed during its evaluation, which takes about as long as a short fit, does not fit again when resumed;
a cell killed during its fit resumes it from ``DCNF.fit``'s checkpoint in the same folder (``fit-checkpoint.pt``,
written every ``eval_every`` iterations; the reference configurations' fits take hours).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, Tuple

from runner.cells import Cell

FLOW_FILE, FIT_FILE, FIT_CHECKPOINT = "flow.zip", "fit.json", "fit-checkpoint.pt"
#: overrides that go to the DCNF constructor, to ``DCNF.fit``, and to the evaluation (``n_test``: the first N
#: held-out trajectories, default all 50; ``emd_points`` / ``marginal_points``: evaluate_flow's sample sizes)
FLOW_KEYS = ("hidden_dims", "sigma_start", "train_divergence")
FIT_KEYS = ("batch_size", "learning_rate", "eval_every", "patience", "validation_fraction")
EVAL_KEYS = ("n_test", "emd_points", "marginal_points")


def check_flow_override(key: str, value: Any, extra: Iterable[str] = ()) -> None:
    """Refuse an override that a flow cell does not take (``extra``: the experiment's own keys)."""
    known = ("iterations", *FLOW_KEYS, *FIT_KEYS, *EVAL_KEYS, *extra)
    if key not in known:
        raise ValueError(f"a flow cell takes no argument {key!r}; it takes: {', '.join(sorted(known))}")


def split_overrides(cell: Cell, iterations: int, flow_keys: Iterable[str] = FLOW_KEYS
                    ) -> Tuple[int, Dict[str, Any], Dict[str, Any], Dict[str, Any]]:
    """(iterations, DCNF kwargs, fit kwargs, evaluation kwargs) of a cell; ``iterations`` is the default."""
    kwargs = cell.kwargs
    flow = {k: kwargs[k] for k in flow_keys if k in kwargs}
    fit = {k: kwargs[k] for k in FIT_KEYS if k in kwargs}
    evaluation = {k: kwargs[k] for k in EVAL_KEYS if k in kwargs}
    return int(kwargs.get("iterations", iterations)), flow, fit, evaluation


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fitted_flow(workdir: Path, fit: Callable[[Path], Tuple[Any, Dict[str, Any]]]) -> Tuple[Any, Dict[str, Any]]:
    """The cell's flow and its fit record (``train_wall_s`` over all attempts, ``fit_resumed_at`` and what ``fit``
    returned): loaded from the cell's folder when an earlier attempt finished its fit, else
    ``fit(checkpoint_path) -> (flow, info)`` (which passes the path to ``DCNF.fit``) and saved there."""
    from sb3_slil.common.atomic import write_text_atomic
    from sb3_slil.flows import DCNF

    flow_path, fit_path = Path(workdir) / FLOW_FILE, Path(workdir) / FIT_FILE
    if flow_path.is_file() and fit_path.is_file():
        return DCNF.load(flow_path, "cpu"), json.loads(fit_path.read_text())
    started = time.perf_counter()
    flow, info = fit(Path(workdir) / FIT_CHECKPOINT)
    summary = flow.training_summary
    info = {**info, "train_wall_s": round(time.perf_counter() - started + summary.get("earlier_attempts_s", 0), 1),
            "fit_resumed_at": summary.get("resumed_at_iteration")}
    flow.save(flow_path)  # atomic; fit.json last, so that a flow without its record is fitted again
    write_text_atomic(fit_path, json.dumps(info))
    return flow, info


def evaluation_row(flow, fit_info: Dict[str, Any], cell: Cell, iterations: int, evaluation: Dict[str, Any],
                   workdir: Path) -> Dict[str, Any]:
    """One result row: how the flow was fitted, and every ``evaluate_flow`` key (rounded to 4 digits) on the
    task's held-out trajectories, with the cell's seed for the latent distances' subsampling."""
    import torch

    from sb3_slil.experts.demonstrations import load_demonstrations
    from sb3_slil.metrics import EMD_POINTS, MARGINAL_POINTS, evaluate_flow

    test = load_demonstrations(cell.task, "test", evaluation.get("n_test"))
    result = evaluate_flow(flow, test, evaluation.get("emd_points", EMD_POINTS), cell.seed,
                           evaluation.get("marginal_points", MARGINAL_POINTS))
    summary = flow.training_summary
    return {
        "dim": flow.dim, "iterations": iterations, "iterations_run": summary["iterations"],
        "train_states": fit_info["train_states"], "hidden_dims": " ".join(map(str, flow.hidden_dims)),
        "solver": f"{flow.solver.method}x{flow.solver.n_steps}", "threads": torch.get_num_threads(),
        "validation_split": summary["validation_split"], "val_log_prob": "" if summary["best_val_log_prob"] is None
        else round(summary["best_val_log_prob"], 4),
        "train_wall_s": fit_info["train_wall_s"], "fit_resumed_at": fit_info.get("fit_resumed_at") or "",
        "test_trajectories": len(test),
        **{key: round(value, 4) if isinstance(value, float) else value for key, value in result.items()},
        "flow_sha256": sha256(Path(workdir) / FLOW_FILE),
    }
