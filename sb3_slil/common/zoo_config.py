"""Read RL-Zoo hyperparameter files without ``eval`` (DESIGN §5: RL-Zoo evals ``policy_kwargs`` strings).

YAML is read with ``yaml.safe_load``; a ``policy_kwargs`` string is parsed as a Python expression and only
literals, ``dict(...)`` calls and ``nn.<Module>`` / ``th.nn.<Module>`` names are accepted.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any, Dict

import yaml

from sb3_slil.common.errors import SLILInputError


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
