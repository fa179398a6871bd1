"""Read RL-Zoo hyperparameter files without ``eval`` (RL-Zoo itself ``eval``s ``policy_kwargs`` strings).

YAML is read with ``yaml.safe_load``; a ``policy_kwargs`` string is parsed as a Python expression and only
literals, ``dict(...)`` calls and ``nn.<Module>`` / ``th.nn.<Module>`` names are accepted.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import yaml

from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR

#: keys of an RL-Zoo entry that configure the experiment (env, normalization, budget) rather than the algorithm
ZOO_ONLY_KEYS = ("n_envs", "n_timesteps", "normalize", "policy", "env_wrapper", "frame_stack")


def _eval_node(node: ast.AST, where: str) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_eval_node(n, where) for n in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        return {_eval_node(k, where): _eval_node(v, where) for k, v in zip(node.keys, node.values, strict=False)}
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_eval_node(node.operand, where)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {kw.arg: _eval_node(kw.value, where) for kw in node.keywords}
    if isinstance(node, ast.Attribute):
        dotted = ast.unparse(node)
        if dotted.startswith(("nn.", "th.nn.", "torch.nn.")):
            import torch.nn

            name = dotted.rsplit(".", 1)[1]
            if hasattr(torch.nn, name):
                return getattr(torch.nn, name)
    raise SLILInputError(f"{where}: unsupported expression {ast.unparse(node)!r} in policy_kwargs")


def parse_policy_kwargs(text: str, where: str = "policy_kwargs") -> Dict[str, Any]:
    """Turn RL-Zoo's ``"dict(net_arch=[64], activation_fn=nn.ReLU)"`` into a dict, without ``eval``."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise SLILInputError(f"{where}: policy_kwargs is not a Python expression: {exc.msg}") from None
    value = _eval_node(tree.body, where)
    if not isinstance(value, dict):
        raise SLILInputError(f"{where}: policy_kwargs must be a dict, got {type(value).__name__}")
    return value


def read_zoo_entry(path: Path, key: str) -> Dict[str, Any]:
    """One entry of an RL-Zoo YAML file, anchors resolved and ``policy_kwargs`` parsed."""
    with open(path) as handle:
        config = yaml.safe_load(handle)
    if not isinstance(config, dict) or key not in config:
        raise SLILInputError(f"{path}: no entry {key!r}")
    entry = dict(config[key])
    if isinstance(entry.get("policy_kwargs"), str):
        entry["policy_kwargs"] = parse_policy_kwargs(entry["policy_kwargs"], f"{path}:{key}")
    return entry


def zoo_hyperparams_file(algo: str) -> Path:
    """RL-Zoo's own ``hyperparams/{algo}.yml`` as installed."""
    import rl_zoo3

    return Path(rl_zoo3.__file__).resolve().parent / "hyperparams" / f"{algo}.yml"


def vecnormalize_kwargs(value: Any, where: str) -> Optional[Dict[str, Any]]:
    """RL-Zoo's ``normalize`` entry as VecNormalize kwargs (None: no VecNormalize).

    RL-Zoo accepts a bool, a dict, or a string it ``eval``s (``"{'norm_obs': True, 'norm_reward': False}"``,
    ``"dict(norm_obs=True)"``); the string is parsed here with the same literal-only reader as policy_kwargs.
    """
    if isinstance(value, str):
        value = parse_policy_kwargs(value, f"{where}: normalize")
    if isinstance(value, dict):
        return dict(value)
    if isinstance(value, bool):
        return {} if value else None
    raise SLILInputError(f"{where}: normalize must be a bool, a dict or a dict expression, got {value!r}")


@dataclass(frozen=True)
class ZooConfig:
    """One RL-Zoo entry split the way ``rl_zoo3.exp_manager.ExperimentManager`` splits it."""

    #: keyword arguments of the algorithm's constructor (without ``policy``)
    algo_kwargs: Dict[str, Any]
    policy: str = "MlpPolicy"
    n_envs: int = 1
    #: VecNormalize kwargs, or None when the entry does not normalize
    normalize_kwargs: Optional[Dict[str, Any]] = None
    n_timesteps: Optional[int] = None
    extra: Dict[str, Any] = field(default_factory=dict)


def zoo_config(path: Path, key: str) -> ZooConfig:
    """Read ``key`` of the RL-Zoo file ``path`` as RL-Zoo would run it.

    As in RL-Zoo 2.3's ``_preprocess_normalization``, VecNormalize uses the algorithm's ``gamma`` when the entry
    has one; the experiment-only keys (:data:`ZOO_ONLY_KEYS`) are kept out of the algorithm's kwargs.
    """
    entry = read_zoo_entry(path, key)
    normalize_kwargs = vecnormalize_kwargs(entry.get("normalize", False), f"{path}:{key}")
    if normalize_kwargs is not None and "gamma" in entry:
        normalize_kwargs["gamma"] = entry["gamma"]
    n_timesteps = entry.get("n_timesteps")
    return ZooConfig(
        algo_kwargs={k: v for k, v in entry.items() if k not in ZOO_ONLY_KEYS},
        policy=entry.get("policy", "MlpPolicy"),
        n_envs=int(entry.get("n_envs", 1)),
        normalize_kwargs=normalize_kwargs,
        n_timesteps=int(n_timesteps) if n_timesteps is not None else None,
        extra={k: entry[k] for k in ("env_wrapper", "frame_stack") if k in entry},
    )


def slil_hyperparams_file() -> Path:
    """The package's ``slil.yml`` (``sb3_slil.zoo.HYPERPARAMS``; the repository's hyperparams/slil.yml)."""
    return DATA_DIR / "hyperparams" / "slil.yml"


#: the entry of an RL-Zoo file that an env without its own entry takes (slil.yml, dril.yml, pwil_ppo.yml have one)
DEFAULT_ENTRY = "default"


def entry_key(path: Path, env_id: Optional[str]) -> str:
    """The key of ``path`` that ``env_id`` reads: its own entry, else :data:`DEFAULT_ENTRY`.

    :raises SLILInputError: neither exists (naming both).
    """
    with open(path) as handle:
        config = yaml.safe_load(handle)
    if not isinstance(config, dict):
        raise SLILInputError(f"{path}: not an RL-Zoo hyperparameter file (no mapping of env ids)")
    if env_id is not None and env_id in config:
        return env_id
    if DEFAULT_ENTRY in config:
        return DEFAULT_ENTRY
    raise SLILInputError(f"{path}: no entry {env_id!r} and no {DEFAULT_ENTRY!r} entry")


def slil_config(env_id: Optional[str], path: Optional[Path] = None) -> ZooConfig:
    """SLIL's entry for ``env_id`` in ``slil.yml`` (or ``path``), split as RL-Zoo splits it: the env's own entry,
    else (any env but the paper's tasks, or ``None`` for one without an id) the file's ``default`` entry, as
    ``python -m rl_zoo3.train --algo slil`` reads it too (:mod:`sb3_slil.zoo`).

    :param env_id: the entry's key (the env id, ``sb3_slil/Reacher4-v0`` included).
    :param path: another file in RL-Zoo's format; default :func:`slil_hyperparams_file`.
    """
    path = Path(path) if path is not None else slil_hyperparams_file()
    return zoo_config(path, entry_key(path, env_id))


# ----------------------------------------------------- the PPO settings every PPO-based method shares
def slil_only_keys() -> List[str]:
    """SLIL's constructor arguments that PPO does not take (a PPO-based baseline drops them from slil.yml)."""
    import inspect

    from stable_baselines3 import PPO

    from sb3_slil.slil import SLIL

    ppo = set(inspect.signature(PPO.__init__).parameters)
    return sorted(set(inspect.signature(SLIL.__init__).parameters) - ppo - {"ppo_kwargs"})


def task_config(env_id: Optional[str]):
    """The task's entry in slil.yml (the PPO settings every PPO-based method shares); for an env without one (any
    env but the paper's tasks, or one without an id) slil.yml's ``default`` entry."""
    return slil_config(env_id)


def ppo_settings(env_id: Optional[str], hyperparams: Dict[str, Any],
                 keep_slil_keys: bool = False) -> Tuple[Dict[str, Any], int, Any]:
    """(algorithm kwargs, n_envs, VecNormalize kwargs or None) for a PPO-based method on ``env_id``: the task's
    slil.yml entry (without SLIL's own keys unless ``keep_slil_keys``), then ``hyperparams`` (``n_envs`` and
    ``normalize`` among them) on top.  A ``policy_kwargs`` string is read as RL-Zoo reads its files'
    (``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``, without ``eval``), so a sweep's JSON overrides can
    name an activation."""
    from sb3_slil.common.checks import positive_int

    config = task_config(env_id)
    dropped = set() if keep_slil_keys else set(slil_only_keys())
    kwargs = {k: v for k, v in (config.algo_kwargs if config else {}).items() if k not in dropped}
    kwargs.update(hyperparams)
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = parse_policy_kwargs(kwargs["policy_kwargs"], "policy_kwargs")
    n_envs = positive_int(kwargs.pop("n_envs", config.n_envs if config else 1), "n_envs")
    normalize = config.normalize_kwargs if config else None
    if "normalize" in kwargs:
        normalize = vecnormalize_kwargs(kwargs.pop("normalize"), "normalize")
    if normalize is not None and "gamma" in kwargs:
        normalize = {**normalize, "gamma": kwargs["gamma"]}  # as RL-Zoo: VecNormalize discounts like the algorithm
    return kwargs, n_envs, normalize


# ----------------------------------------------- named entries: a method's tuned settings beside its defaults
def format_policy_kwargs(kwargs: Dict[str, Any]) -> str:
    """The string form RL-Zoo files give ``policy_kwargs`` (``"dict(net_arch=[64], activation_fn=nn.ReLU)"``),
    which :func:`parse_policy_kwargs` reads back to ``kwargs``: torch.nn classes are written ``nn.<Name>``, and
    the rest must be literals (numbers, strings, bools, None, lists, tuples, dicts)."""

    def literal(value: Any) -> str:
        if isinstance(value, type):
            import torch.nn

            if getattr(torch.nn, value.__name__, None) is value:
                return f"nn.{value.__name__}"
            raise SLILInputError(f"policy_kwargs: {value!r} is not a torch.nn class")
        if isinstance(value, dict):
            return "{" + ", ".join(f"{literal(k)}: {literal(v)}" for k, v in value.items()) + "}"
        if isinstance(value, (list, tuple)):
            items = ", ".join(literal(v) for v in value)
            return f"[{items}]" if isinstance(value, list) else f"({items}{',' if len(value) == 1 else ''})"
        if value is None or isinstance(value, (bool, int, float, str)):
            return repr(value)
        raise SLILInputError(f"policy_kwargs: {value!r} ({type(value).__name__}) has no literal form")

    if not isinstance(kwargs, dict):
        raise SLILInputError(f"policy_kwargs must be a dict, got {type(kwargs).__name__}")
    return "dict(" + ", ".join(f"{key}={literal(value)}" for key, value in kwargs.items()) + ")"


def hyperparams_file(method: str) -> Path:
    """``sb3_slil/data/hyperparams/<method>.yml``: where a method's named entries (``Walker2d-v4-tuned``) live, in
    RL-Zoo's format.  For slil, dril, pwil_ppo and pwil it is the file RL-Zoo's ``--algo`` reads too; kde (whose
    RL-Zoo config is slil.yml), gail and bc have one for their named entries only."""
    return DATA_DIR / "hyperparams" / f"{method}.yml"


def entry_hyperparams(method: str, key: str, path: Optional[Path] = None) -> Dict[str, Any]:
    """The keyword arguments of entry ``key`` (e.g. ``Walker2d-v4-tuned``) of ``method``'s hyperparameters file,
    for ``make_learner(method, env, **them)``: JSON data as the file holds them (``policy_kwargs`` and
    ``normalize`` in RL-Zoo's string form, which every builder reads without ``eval``), so they can also be a
    runner cell's overrides; RL-Zoo's budget ``n_timesteps`` is left out (the caller sets the budget).

    :param path: another file; default :func:`hyperparams_file`.
    :raises SLILInputError: no such file or entry (naming both).
    """
    path = Path(path) if path is not None else hyperparams_file(method)
    if not path.is_file():
        raise SLILInputError(f"{path}: no hyperparameters file for {method!r}")
    with open(path) as handle:
        config = yaml.safe_load(handle)
    if not isinstance(config, dict) or not isinstance(config.get(key), dict):
        raise SLILInputError(f"{path}: no entry {key!r}")
    entry = {k: v for k, v in config[key].items() if k != "n_timesteps"}
    if isinstance(entry.get("policy_kwargs"), str):  # fail here, on the file, rather than in a builder later
        parse_policy_kwargs(entry["policy_kwargs"], f"{path}:{key}")
    if "normalize" in entry:
        vecnormalize_kwargs(entry["normalize"], f"{path}:{key}")
    return entry


def _block_markers(key: str) -> Tuple[str, str]:
    return f"# >>> {key}: ", f"# <<< {key}"


def write_entry(path: Path, key: str, entry: Dict[str, Any], comment: Tuple[str, ...] = (),
                header: str = "", replace: bool = False, by: str = "a program") -> None:
    """Add entry ``key`` to the RL-Zoo file ``path`` (atomically), keeping every other entry, anchor and comment
    as it is: the entry goes at the end between two marker comments, with ``comment`` lines above it, so that a
    later call with ``replace=True`` rewrites exactly that block.

    :param entry: the entry's keys, JSON data (``policy_kwargs`` and ``normalize`` in RL-Zoo's string form).
    :param header: the text a new file starts with (comment lines), when ``path`` does not exist.
    :param by: what wrote it, named in the block's first line (which says to rewrite it the same way).
    :raises SLILInputError: ``key`` is there already (without ``replace``, or not written by this function).
    """
    from sb3_slil.common.atomic import write_text_atomic

    path = Path(path)
    text = path.read_text() if path.is_file() else header
    config = yaml.safe_load(text) if text.strip() else {}
    if config is None:
        config = {}
    if not isinstance(config, dict):
        raise SLILInputError(f"{path}: not an RL-Zoo hyperparameter file (no mapping of env ids)")
    begin, end = _block_markers(key)
    if key in config:
        lines = text.splitlines(keepends=True)
        starts = [i for i, line in enumerate(lines) if line.startswith(begin)]
        stops = [i for i, line in enumerate(lines) if line.rstrip("\n") == end]
        if not replace:
            raise SLILInputError(f"{path}: has an entry {key!r} already (replace it explicitly)")
        if len(starts) != 1 or len(stops) != 1 or stops[0] < starts[0]:
            raise SLILInputError(f"{path}: entry {key!r} was not written by write_entry; change it by hand")
        first = starts[0] - 1 if starts[0] > 0 and not lines[starts[0] - 1].strip() else starts[0]
        text = "".join(lines[:first] + lines[stops[0] + 1:])
    body = yaml.safe_dump({key: dict(entry)}, sort_keys=True, default_flow_style=False, width=float("inf"))
    block = [f"{begin}written by {by}; rewrite it the same way, not by hand"]
    block += [f"# {line}" if line else "#" for line in comment]
    text = text.rstrip("\n") + "\n\n" + "\n".join(block) + "\n" + body + end + "\n"
    written = yaml.safe_load(text)
    if not isinstance(written, dict) or written.get(key) != dict(entry):
        raise SLILInputError(f"{path}: entry {key!r} does not read back as written")
    write_text_atomic(path, text.lstrip("\n"))
