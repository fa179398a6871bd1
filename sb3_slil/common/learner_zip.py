"""The save format of the learners that are no SB3 algorithm (BC, GAIL, GPRIL): JSON settings and tensor
weights, read back without unpickling anything.

A learner zip holds two members:

- :data:`SETTINGS_MEMBER`: ``{"format", "version", "method", "data"}``, where ``data`` is the learner's settings
  as JSON.  What JSON lacks is tagged: a gymnasium space as ``{"__space__": ...}`` (the description of
  :func:`sb3_slil.common.safe_zip.describe_space`), an allow-listed class (an activation, an optimizer) as
  ``{"__class__": "torch.nn.modules.activation.ReLU"}``, a non-finite float as ``{"__float__": "inf"}``;
- :data:`WEIGHTS_MEMBER`: ``{name: state dict or tensor}`` written by ``torch.save`` and read with
  ``torch.load(weights_only=True)``, which admits tensors and plain containers only.

Zips saved by sb3_slil before this format (SB3's ``save_to_zip_file``, whose ``data`` member is cloudpickled)
are read only when the caller passes ``safe=False``.
"""

from __future__ import annotations

import io
import json
import math
import pickle
import zipfile
from pathlib import Path
from typing import Any, Dict, Tuple, Union

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_slil.common.atomic import atomic_path
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.safe_zip import build_space, describe_space, open_zip, policy_kwarg_classes, read_json_member

SETTINGS_MEMBER = "sb3_slil_learner.json"
WEIGHTS_MEMBER = "weights.pth"
FORMAT = "sb3_slil.learner"
FORMAT_VERSION = 1
#: settings are a few kB; anything much larger is not one of ours
MAX_SETTINGS_BYTES = 1 << 20


def _allowed_classes() -> Dict[str, type]:
    return {name: cls for table in policy_kwarg_classes().values() for name, cls in table.items()}


def encode(value: Any, where: str) -> Any:
    """``value`` as strict JSON, with spaces, allow-listed classes and non-finite floats tagged."""
    if isinstance(value, np.generic) and value.shape == ():
        value = value.item()
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else {"__float__": str(value)}
    if isinstance(value, spaces.Space):
        return {"__space__": describe_space(value, where)}
    if isinstance(value, type):
        name = f"{value.__module__}.{value.__qualname__}"
        if name not in _allowed_classes():
            raise SLILInputError(f"{where} is the class {name}, which a learner zip cannot name (allowed: "
                                 f"activations, optimizers, SB3's FlattenExtractor)")
        return {"__class__": name}
    if isinstance(value, (list, tuple)):
        return [encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise SLILInputError(f"{where} has keys that are not strings")
        if any(k.startswith("__") and k.endswith("__") for k in value):
            raise SLILInputError(f"{where} has a key of the form __name__, which the format reserves")
        return {k: encode(v, f"{where}.{k}") for k, v in value.items()}
    raise SLILInputError(f"{where} is a {type(value).__name__}, which a learner zip cannot hold")


def decode(value: Any, where: str) -> Any:
    """The inverse of :func:`encode`: tags back to spaces, allow-listed classes and floats, checked."""
    if isinstance(value, list):
        return [decode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if not isinstance(value, dict):
        return value
    if "__space__" in value:
        return build_space(value["__space__"], where)
    if "__class__" in value:
        cls = _allowed_classes().get(value["__class__"]) if isinstance(value["__class__"], str) else None
        if cls is None:
            raise SLILInputError(f"{where}: class {value['__class__']!r:.80} is not an allow-listed class")
        return cls
    if "__float__" in value:
        if value["__float__"] not in ("inf", "-inf", "nan"):
            raise SLILInputError(f"{where}: {value['__float__']!r:.40} is not inf, -inf or nan")
        return float(value["__float__"])
    return {k: decode(v, f"{where}.{k}") for k, v in value.items()}


def save_learner(path: Union[str, Path], method: str, data: Dict[str, Any], params: Dict[str, Any]) -> Path:
    """Write a learner's settings and weights to ``path`` (``.zip`` added to a path without suffix, as SB3 does),
    in one atomic replace: a killed save leaves the old file, never a cut one."""
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".zip")
    settings = {"format": FORMAT, "version": FORMAT_VERSION, "method": method, "data": encode(data, "data")}
    weights = io.BytesIO()
    th.save(params, weights)
    with atomic_path(path, suffix=".zip") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SETTINGS_MEMBER, json.dumps(settings, indent=1, allow_nan=False) + "\n")
            archive.writestr(WEIGHTS_MEMBER, weights.getvalue())
    return path


def _zip_path(path: Union[str, Path]) -> Path:
    path = Path(path)
    if not path.exists() and path.suffix == "" and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")  # as SB3's load
    return path


def read_header(path: Union[str, Path]) -> Dict[str, Any]:
    """The checked settings member of a learner zip (``method`` and ``data`` still encoded)."""
    path = _zip_path(path)
    with open_zip(path) as archive:
        names = archive.namelist()
        if SETTINGS_MEMBER not in names:
            if "data" in names:
                raise LegacyLearner(path)
            raise SLILInputError(f"{path}: not a sb3_slil learner (no {SETTINGS_MEMBER} member)")
        header = read_json_member(archive, path, SETTINGS_MEMBER, MAX_SETTINGS_BYTES)
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise SLILInputError(f"{path}: {SETTINGS_MEMBER} is not a sb3_slil learner description")
    if header.get("version") != FORMAT_VERSION:
        raise SLILInputError(f"{path}: learner format version {header.get('version')!r}, this sb3_slil reads "
                             f"version {FORMAT_VERSION}")
    if not isinstance(header.get("method"), str) or not isinstance(header.get("data"), dict):
        raise SLILInputError(f"{path}: {SETTINGS_MEMBER} lacks its method or its data")
    return header


class LegacyLearner(SLILInputError):
    """A learner zip in the pickled format sb3_slil wrote before :data:`SETTINGS_MEMBER` existed."""

    def __init__(self, path):
        self.path = path
        super().__init__(f"{path}: saved by an older sb3_slil in SB3's pickled format, so it cannot be loaded "
                         f"without unpickling; only if you trust where it came from, load it with safe=False")


def read_learner(path: Union[str, Path], device, safe: bool = True) -> Tuple[Dict[str, Any], Dict[str, Any]]:
    """(data, params) of a zip written by :func:`save_learner`, unpickling nothing.

    :param safe: WARNING: ``False`` also reads the older pickled format (SB3's ``load_from_zip_file``), which runs
        whatever code a tampered file carries: only for files you made or trust.
    """
    path = _zip_path(path)
    try:
        header = read_header(path)
    except LegacyLearner:
        if safe:
            raise
        from stable_baselines3.common.save_util import load_from_zip_file

        data, params, _ = load_from_zip_file(path, device=device)
        if data is None or "method" not in data:
            raise SLILInputError(f"{path}: not a sb3_slil learner (no 'method' in its data)") from None
        return data, params
    data = decode(header["data"], f"{path}: data")
    data["method"] = header["method"]
    with open_zip(path) as archive:
        if WEIGHTS_MEMBER not in archive.namelist():
            raise SLILInputError(f"{path}: member {WEIGHTS_MEMBER} is missing")
        payload = archive.read(WEIGHTS_MEMBER)
    try:
        params = th.load(io.BytesIO(payload), map_location=device, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise SLILInputError(f"{path}: {WEIGHTS_MEMBER} is not a plain tensor file ({first:.200})") from None
    if not isinstance(params, dict):
        raise SLILInputError(f"{path}: {WEIGHTS_MEMBER} holds no dict of weights")
    return data, params


__all__ = ["LegacyLearner", "SETTINGS_MEMBER", "WEIGHTS_MEMBER", "decode", "encode", "read_header", "read_learner",
           "save_learner"]
