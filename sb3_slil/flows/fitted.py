"""A DCNF fitted on the caller's own demonstrations, once: cached by a fingerprint of the states and the fit.

SLIL needs a density of the expert's states.  The paper's tasks ship one (:mod:`sb3_slil.flows.pretrained`); for
any other env, ``SLIL(policy, env, demonstrations=...)`` without ``flow=`` calls :func:`fit_for_demonstrations`,
which fits a DCNF on the demonstrations' states with the bundled flows' settings (the ``dcnf`` preset of
:mod:`sb3_slil.flows.presets`, 2000 iterations, seed 0; ``flow_kwargs`` changes any of them), checks it on
held-out trajectories and calibrates the soft reward on the training states (``DCNF.fit`` does both), and saves it
under ``<cache>/flows/fitted/`` named by the SHA-256 of the states (their bytes, shape and trajectory boundaries)
and the fit's settings.  The same demonstrations with the same settings load that file instead of fitting again;
any change to either is another fingerprint, so a stale flow is never reused.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Sequence

import numpy as np

from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import cache_dir, slug
from sb3_slil.flows.pretrained import PRETRAINED_ITERATIONS, PRETRAINED_SEED

#: bumped when what the fingerprint covers, or how a fit uses it, changes
FINGERPRINT_VERSION = 1

#: ``flow_kwargs`` keys: the DCNF's own settings (``None`` leaves the variant's) ...
FLOW_SETTINGS = ("variant", "hidden_dims", "sigma_start", "activation", "train_divergence", "solver", "seed")
#: ... and ``DCNF.fit``'s
FIT_SETTINGS = ("n_iterations", "batch_size", "learning_rate", "validation_fraction", "eval_every", "patience",
                "weight_decay")
#: keys that change how a fit is shown, not what it makes (left out of the fingerprint)
DISPLAY_SETTINGS = ("progress_bar",)

#: the fit a flow gets when ``flow_kwargs`` says nothing: the bundled flows' (``benchmarks`` pretrained_flows)
DEFAULT_SETTINGS: Dict[str, Any] = {
    "variant": "dcnf", "hidden_dims": None, "sigma_start": None, "activation": None, "train_divergence": None,
    "solver": None, "seed": PRETRAINED_SEED, "n_iterations": PRETRAINED_ITERATIONS, "batch_size": 512,
    "learning_rate": 1e-3, "validation_fraction": 0.1, "eval_every": 100, "patience": 10, "weight_decay": None,
}

#: a flow needs at least this many states, and at least this many per dimension of the state
MIN_STATES = 50
MIN_STATES_PER_DIM = 10


def _plain(value: Any) -> bool:
    if value is None or isinstance(value, (bool, int, float, str)):
        return not isinstance(value, float) or math.isfinite(value)
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    return False


def check_flow_kwargs(flow_kwargs: Any, where: str = "flow_kwargs") -> Optional[Dict[str, Any]]:
    """``flow_kwargs`` as a plain dict of known keys (None stays None), so that it is JSON a safe save can
    describe and a file cannot smuggle anything else in.

    :raises SLILInputError: not a dict, an unknown key (naming the known ones), or a value that is not plain JSON.
    """
    if flow_kwargs is None:
        return None
    if not isinstance(flow_kwargs, dict):
        raise SLILInputError(f"{where} must be a dict, got {type(flow_kwargs).__name__}")
    known = (*FLOW_SETTINGS, *FIT_SETTINGS, *DISPLAY_SETTINGS)
    out: Dict[str, Any] = {}
    for key, value in flow_kwargs.items():
        if key not in known:
            raise SLILInputError(f"{where}: unknown key {key!r}; known: {', '.join(known)}")
        if isinstance(value, tuple):
            value = list(value)
        if isinstance(value, (np.integer, np.floating)):
            value = value.item()
        if not _plain(value):
            raise SLILInputError(f"{where}[{key!r}] must be a number, string, bool, None or a list or dict of "
                                 f"them, got {value!r:.60}")
        out[key] = value
    return out


def fit_settings(flow_kwargs: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """:data:`DEFAULT_SETTINGS` with ``flow_kwargs`` on top (display keys left out): what the fingerprint
    covers."""
    flow_kwargs = check_flow_kwargs(flow_kwargs) or {}
    return {**DEFAULT_SETTINGS, **{k: v for k, v in flow_kwargs.items() if k not in DISPLAY_SETTINGS}}


def check_enough_states(n_states: int, dim: int, where: str) -> None:
    """Refuse a fit on fewer than ``max(MIN_STATES, MIN_STATES_PER_DIM · dim)`` states."""
    needed = max(MIN_STATES, MIN_STATES_PER_DIM * dim)
    if n_states < needed:
        raise SLILInputError(f"{where}: {n_states} states are too few to fit a flow on {dim}-dimensional states "
                             f"(at least {needed}): record more demonstrations, or pass flow=")


def fingerprint(states: np.ndarray, groups: np.ndarray, settings: Dict[str, Any]) -> str:
    """SHA-256 of the states (float32 bytes and shape), their trajectory boundaries and the fit's settings."""
    digest = hashlib.sha256()
    digest.update(f"sb3_slil.flows.fitted/{FINGERPRINT_VERSION}".encode())
    digest.update(json.dumps(settings, sort_keys=True).encode())
    states = np.ascontiguousarray(states, dtype=np.float32)
    digest.update(json.dumps(list(states.shape)).encode())
    digest.update(states.tobytes())
    digest.update(np.ascontiguousarray(groups, dtype=np.int64).tobytes())
    return digest.hexdigest()


def fitted_path(env_id: Optional[str], key: str) -> Path:
    """Where the flow of fingerprint ``key`` is cached."""
    return cache_dir() / "flows" / "fitted" / f"{slug(env_id) if env_id else 'env'}-{key[:24]}.zip"


def _build(dim: int, settings: Dict[str, Any], env_id: Optional[str], device):
    from sb3_slil.flows.cnf import SolverConfig
    from sb3_slil.flows.dcnf import DCNF

    solver = settings["solver"]
    if solver is not None:
        if not isinstance(solver, dict):
            raise SLILInputError(f"flow_kwargs['solver'] must be a dict of SolverConfig fields, got "
                                 f"{solver!r:.60}")
        try:
            solver = SolverConfig(**solver)
        except TypeError as exc:
            raise SLILInputError(f"flow_kwargs['solver']: {exc}") from None
    return DCNF(dim, variant=settings["variant"], hidden_dims=settings["hidden_dims"],
                sigma_start=settings["sigma_start"], solver=solver, train_divergence=settings["train_divergence"],
                device=device, seed=settings["seed"], env_id=env_id, activation=settings["activation"])


def _describe(flow, settings: Dict[str, Any]) -> str:
    return f"{flow.variant} preset, hidden {'x'.join(map(str, flow.hidden_dims))}, {settings['n_iterations']} " \
           f"iterations"


def fit_for_demonstrations(trajectories: Sequence, env_id: Optional[str] = None,
                           flow_kwargs: Optional[Dict[str, Any]] = None, device="auto",
                           log: Optional[Callable[[str], None]] = print, who: str = "SLIL",
                           why: Optional[str] = None):
    """The DCNF of these demonstrations' states: loaded from the cache when these states were fitted with these
    settings before, else fitted now (progress bar), checked, calibrated and cached.

    :param trajectories: ``imitation`` trajectories (every state, the last observations included, is fitted;
        whole trajectories are held out for the check).
    :param env_id: recorded in the flow (and in the cached file's name); None for an env without an id.
    :param flow_kwargs: changes to :data:`DEFAULT_SETTINGS` (keys: :data:`FLOW_SETTINGS`, :data:`FIT_SETTINGS`,
        and ``progress_bar``).
    :param device: where the flow fits and runs.
    :param log: receives one line: what was fitted, on how many states, how long it took, the held-out
        log-likelihood, the calibration and the file (or that the cached flow was reused); None: silent.
    :param who: names the caller in that line.
    :param why: says in that line why a flow is fitted (default: that none was given and none is bundled).
    :raises SLILInputError: too few states (:func:`check_enough_states`), bad ``flow_kwargs``, or a fit whose
        held-out log-likelihood is not finite.
    """
    from sb3_slil.flows.dcnf import DCNF
    from sb3_slil.metrics import trajectory_groups, trajectory_states

    flow_kwargs = check_flow_kwargs(flow_kwargs) or {}
    settings = fit_settings(flow_kwargs)
    trajectories = list(trajectories)
    states = trajectory_states(trajectories, include_last=True).astype(np.float32)
    states = states.reshape(len(states), -1)
    groups = trajectory_groups(trajectories, include_last=True)
    dim = states.shape[1]
    task = env_id or "the env"
    check_enough_states(len(states), dim,
                        f"{who}: the demonstrations of {task} ({len(trajectories)} trajectories)")
    key = fingerprint(states, groups, settings)
    path = fitted_path(env_id, key)
    if path.is_file():
        flow = DCNF.load(path, device)
        if (flow.extra_metadata or {}).get("fingerprint") == key and flow.dim == dim:
            if log is not None:
                summary = flow.training_summary or {}
                log(f"{who}: reusing the DCNF fitted before on these {len(states)} demonstration states of {task} "
                    f"with these settings ({path}; held-out log-likelihood "
                    f"{_number(summary.get('best_val_log_prob'))})")
            return flow
        warnings.warn(f"{path} is not the flow its name says (fingerprint differs): fitting again", stacklevel=2)
    flow = _build(dim, settings, env_id, device)
    flow.extra_metadata = {"n_trajectories": len(trajectories), "fingerprint": key, "fit_settings": settings,
                           "fitted_by": "sb3_slil.flows.fitted"}
    started = time.perf_counter()
    flow.fit(states, n_iterations=settings["n_iterations"], batch_size=settings["batch_size"],
             learning_rate=settings["learning_rate"], validation_fraction=settings["validation_fraction"],
             eval_every=settings["eval_every"], patience=settings["patience"],
             weight_decay=settings["weight_decay"], groups=groups,
             progress_bar=bool(flow_kwargs.get("progress_bar", True)),
             checkpoint_path=path.with_name(path.name + ".fit-checkpoint.pt"))
    seconds = time.perf_counter() - started
    summary = flow.training_summary
    held_out = summary.get("best_val_log_prob")
    if held_out is not None and not math.isfinite(held_out):
        raise SLILInputError(f"{who}: the DCNF fitted on {len(states)} states of {task} gives its held-out "
                             f"trajectories a log-likelihood of {held_out}: the demonstrations are too few or too "
                             f"spread for a density; record more, or pass flow=")
    calibration = flow.calibration or {}
    if held_out is not None and calibration and held_out < calibration["log_prob_low"]:
        warnings.warn(f"{who}: held-out demonstration states of {task} average a log-likelihood of "
                      f"{held_out:.2f}, below the 5% quantile of the training states "
                      f"({calibration['log_prob_low']:.2f}): the flow fits its {summary['n_states']} training "
                      f"states much better than new ones; more demonstrations would make the density reward more "
                      f"reliable", stacklevel=2)
    flow.save(path)
    if log is not None:
        held = f"the other {summary['n_validation']}" + (
            " (whole trajectories)" if summary.get("validation_split") == "trajectory" else "")
        why = why or f"no flow= given and {task} has no bundled flow"
        log(f"{who}: {why}, so fitted a DCNF ({_describe(flow, settings)}) on {summary['n_states']} of the "
            f"{len(states)} states of {len(trajectories)} demonstrations in {seconds:.1f} s: held-out "
            f"log-likelihood {_number(held_out)} on {held}; soft reward calibrated on the training states "
            f"(5% quantile {_number(calibration.get('log_prob_low'))}, median "
            f"{_number(calibration.get('log_prob_median'))}); cached as {path}")
    return flow


def _number(value: Any) -> str:
    return "n/a" if value is None else f"{value:.2f}"
