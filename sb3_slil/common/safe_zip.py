"""Load Stable-Baselines3 zips without unpickling anything: a plain-JSON description beside SB3's own members.

SB3's ``data`` member is JSON whose spaces, schedules, classes and buffers are cloudpickled, so ``load`` runs
whatever code a tampered zip carries.  SB3's format cannot change, so :func:`save_model` adds one member,
:data:`SAFE_MEMBER`, describing what a model needs in plain JSON:

- ``observation_space`` / ``action_space``: ``Box`` (dtype, shape, bounds element by element; infinities as the
  strings ``"inf"`` / ``"-inf"``) or ``Discrete`` (n, start);
- ``policy_class``: one of :func:`policy_classes` (SLIL's, PPO's, TRPO's and SAC's ``MlpPolicy``);
- ``policy_kwargs``: JSON values, plus classes named from a short allow-list per key (``activation_fn``,
  ``optimizer_class``, ``features_extractor_class``) in ``policy_kwargs_classes``;
- ``attributes``: the algorithm's plain hyperparameters and counters (numbers, strings, bools, None and lists or
  dicts of them) — SLIL's own among them; a constant schedule is written as its value, any other schedule makes
  the model undescribable; an off-policy ``train_freq`` is written as ``[frequency, "step" | "episode"]``;
  ``attribute_classes``: an allow-listed rollout or replay buffer class (the replay buffer's contents are never
  in the zip, as in SB3's own);
- ``state_dicts`` / ``torch_variables``: which ``.pth`` members hold the weights.

:func:`load_model` rebuilds the model from that description alone (``data`` is never read) and takes the weights
from SB3's ``.pth`` members with ``torch.load(weights_only=True)``, which admits tensors and plain containers
only.  A model that plain JSON cannot describe (a linear schedule, an action-noise object, a custom policy) still
saves as SB3 would, with a description that says why it cannot be loaded safely; a zip without the member (saved
by SB3 itself, or before sb3_slil wrote one) is refused.  Runtime state of an unfinished rollout (last
observations, episode-info buffers) is not described: a safe load starts from a reset env, as SB3's own ``load``
does when given an env.  What a file can make a safe load allocate is bounded only where the description lists
it (its own size, Box elements); network widths and buffer sizes are the file's to choose, as in any model file.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import pickle
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, List, Optional, Type, Union

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_slil.common.atomic import atomic_path
from sb3_slil.common.errors import SLILInputError

SAFE_MEMBER = "sb3_slil_safe.json"
FORMAT = "sb3_slil.safe_zip"
FORMAT_VERSION = 1
#: a description is a few kB; anything much larger is not one of ours
MAX_DESCRIPTION_BYTES = 1 << 20
#: Box bounds are listed element by element: MlpPolicy spaces are small, and this bounds what a file can allocate
MAX_SPACE_ELEMENTS = 1 << 16
BOX_DTYPES = ("float16", "float32", "float64", "uint8", "int8", "int16", "int32", "int64")
#: state of an unfinished rollout, restarted by a reset env (SB3's load drops ``_last_obs`` too when given an env)
RUNTIME_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")
#: recomputed by ``_setup_model`` (``lr_schedule`` from ``learning_rate``; SAC's batch-norm views of its critic)
DERIVED = ("lr_schedule", "batch_norm_stats", "batch_norm_stats_target")
#: described in their own fields, never among the plain attributes
OWN_FIELDS = ("policy_class", "policy_kwargs", "observation_space", "action_space")

PathOrFile = Union[str, Path, io.BufferedIOBase]


class Undescribable(SLILInputError):
    """A model setting that plain JSON cannot describe (the zip is then saved without a safe description)."""


class MissingDescription(SLILInputError):
    """A zip without :data:`SAFE_MEMBER` (saved by SB3 itself or an older sb3_slil): only a pickled load reads it.

    :param path: the zip.
    :param remedy: how the caller's user may load it anyway, if they trust it (an argument, a CLI flag).
    """

    def __init__(self, path, remedy: str = "load it with safe=False"):
        self.path = path
        super().__init__(f"{path}: no {SAFE_MEMBER} member, so it cannot be loaded without unpickling (saved by "
                         f"Stable-Baselines3 itself or by an older sb3_slil); only if you trust where it came "
                         f"from, {remedy}")


# ----------------------------------------------------------------------------------------------- allow-lists
def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def policy_classes() -> Dict[str, type]:
    """The policies a safe load may build: SLIL's, PPO's, TRPO's and SAC's ``MlpPolicy``, and SLIL's
    ``MixtureMlpPolicy`` (by qualified class name; SAC's for the Humanoid expert, which SAC trains)."""
    from sb3_contrib import TRPO
    from stable_baselines3 import PPO, SAC

    from sb3_slil.slil.policies import MixtureMlpPolicy, MlpPolicy

    aliases = (MlpPolicy, PPO.policy_aliases["MlpPolicy"], TRPO.policy_aliases["MlpPolicy"],
               SAC.policy_aliases["MlpPolicy"], MixtureMlpPolicy)
    return {_qualname(c): c for c in aliases}


def policy_kwarg_classes() -> Dict[str, Dict[str, type]]:
    from stable_baselines3.common.torch_layers import FlattenExtractor

    nn = th.nn
    activations = (nn.Tanh, nn.ReLU, nn.LeakyReLU, nn.ELU, nn.SELU, nn.GELU, nn.SiLU, nn.Sigmoid, nn.Softplus,
                   nn.Identity)
    optimizers = (th.optim.Adam, th.optim.AdamW, th.optim.RMSprop, th.optim.SGD)
    return {"activation_fn": {_qualname(c): c for c in activations},
            "optimizer_class": {_qualname(c): c for c in optimizers},
            "features_extractor_class": {_qualname(FlattenExtractor): FlattenExtractor}}


def _attribute_classes() -> Dict[str, Dict[str, type]]:
    from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer

    from sb3_slil.slil.buffers import DeferredRewardRolloutBuffer

    return {"rollout_buffer_class": {_qualname(c): c for c in (RolloutBuffer, DeferredRewardRolloutBuffer)},
            "replay_buffer_class": {_qualname(ReplayBuffer): ReplayBuffer}}


def _encode_train_freq(value: Any) -> Any:
    """An off-policy algorithm's ``TrainFreq(frequency, unit)`` as ``[frequency, unit]``; anything else as is."""
    from stable_baselines3.common.type_aliases import TrainFreq

    return [value.frequency, value.unit.value] if isinstance(value, TrainFreq) else value


def _decode_train_freq(value: Any, path) -> Any:
    """``[frequency, unit]`` back to the ``(frequency, unit)`` tuple SB3's ``_convert_train_freq`` expects (a
    list would be taken for a frequency)."""
    if isinstance(value, list):
        if len(value) != 2 or not isinstance(value[0], int) or isinstance(value[0], bool) or value[0] < 1 \
                or value[1] not in ("step", "episode"):
            raise SLILInputError(f"{path}: train_freq must be [a positive int, 'step' or 'episode'], "
                                 f"got {value!r:.60}")
        return tuple(value)
    return value


# ---------------------------------------------------------------------------------------------- plain values
def _plain(value: Any, where: str) -> Any:
    """``value`` as strict JSON (numpy scalars become Python ones), or :class:`Undescribable`."""
    if isinstance(value, np.generic) and value.shape == ():
        value = value.item()
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise Undescribable(f"{where} is {value} (JSON has no infinities)")
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise Undescribable(f"{where} has keys that are not strings")
        return {k: _plain(v, f"{where}.{k}") for k, v in value.items()}
    raise Undescribable(f"{where} is a {type(value).__name__} ({value!r:.60})")


def _closure_value(function: Any, qualname: str, module: str, variable: str) -> Optional[float]:
    """The number that ``function``, a closure made by ``module.qualname``, holds in its ``variable`` (None if
    it is not such a closure).  RL-Zoo hands SB3 such closures for the hyperparameters its YAML gives as numbers
    (SB3's ``constant_fn``) or as ``"lin_<value>"`` (its own ``linear_schedule``)."""
    code = getattr(function, "__code__", None)
    if code is None or getattr(function, "__module__", None) != module \
            or getattr(function, "__qualname__", None) != qualname or variable not in code.co_freevars:
        return None
    value = function.__closure__[code.co_freevars.index(variable)].cell_contents
    return float(value) if isinstance(value, (int, float, np.number)) and not isinstance(value, bool) else None


def describe_schedule(value: Any) -> Optional[Dict[str, float]]:
    """An SB3 schedule as plain JSON, or None for one that is not constant or linear.

    ``{"schedule": "constant", "value": v}`` for SB3's ``ConstantSchedule`` and ``constant_fn``;
    ``{"schedule": "linear", "start": a, "end": b, "end_fraction": f}`` for SB3's ``LinearSchedule`` and RL-Zoo's
    ``linear_schedule(v)`` (which is ``LinearSchedule(v, 0, 1)``).
    """
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    if isinstance(value, FloatSchedule):
        value = value.value_schedule
    if isinstance(value, ConstantSchedule):
        return {"schedule": "constant", "value": float(value.val)}
    if isinstance(value, LinearSchedule):
        return {"schedule": "linear", "start": float(value.start), "end": float(value.end),
                "end_fraction": float(value.end_fraction)}
    constant = _closure_value(value, "constant_fn.<locals>.func", "stable_baselines3.common.utils", "val")
    if constant is not None:
        return {"schedule": "constant", "value": constant}
    start = _closure_value(value, "linear_schedule.<locals>.func", "rl_zoo3.utils", "initial_value_")
    if start is not None:
        return {"schedule": "linear", "start": start, "end": 0.0, "end_fraction": 1.0}
    return None


def build_schedule(description: Any, where: str):
    """The schedule a :func:`describe_schedule` dict names (a float for a constant one: ``_setup_model`` wraps
    it), checked field by field."""
    from stable_baselines3.common.utils import LinearSchedule

    if not isinstance(description, dict) or description.get("schedule") not in ("constant", "linear"):
        raise SLILInputError(f"{where}: not a constant or linear schedule")
    names = ("value",) if description["schedule"] == "constant" else ("start", "end", "end_fraction")
    numbers = []
    for name in names:
        value = description.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SLILInputError(f"{where}: {name} must be a finite number, got {value!r:.40}")
        numbers.append(float(value))
    if description["schedule"] == "constant":
        return numbers[0]
    if not 0 < numbers[2] <= 1:
        raise SLILInputError(f"{where}: end_fraction must be in (0, 1], got {numbers[2]}")
    return LinearSchedule(*numbers)


# --------------------------------------------------------------------------------------------------- spaces
def _bounds(array: np.ndarray) -> List[Any]:
    flat = array.ravel().tolist()
    if array.dtype.kind != "f":
        return flat
    return [v if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")) for v in flat]


def describe_space(space: spaces.Space, where: str = "space") -> Dict[str, Any]:
    """A ``Box`` or ``Discrete`` space as plain JSON (exact: floats round-trip through their shortest repr)."""
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.Box):
        if space.dtype.name not in BOX_DTYPES:
            raise Undescribable(f"{where} has dtype {space.dtype}")
        return {"type": "Box", "dtype": space.dtype.name, "shape": list(space.shape), "low": _bounds(space.low),
                "high": _bounds(space.high)}
    raise Undescribable(f"{where} is a {type(space).__name__} (only Box and Discrete are described)")


def _number(value: Any, where: str) -> float:
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SLILInputError(f"{where}: {value!r:.40} is not a number")
    return value


def build_space(description: Any, where: str) -> spaces.Space:
    """The space a :func:`describe_space` dict names, checked field by field before anything is allocated."""
    if not isinstance(description, dict):
        raise SLILInputError(f"{where} is not an object")
    kind = description.get("type")
    if kind == "Discrete":
        n, start = description.get("n"), description.get("start", 0)
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (n, start)) or n < 1:
            raise SLILInputError(f"{where}: Discrete needs an integer n >= 1 and an integer start")
        return spaces.Discrete(n, start=start)
    if kind != "Box":
        raise SLILInputError(f"{where}: type {kind!r} is not Box or Discrete")
    dtype, shape = description.get("dtype"), description.get("shape")
    if dtype not in BOX_DTYPES:
        raise SLILInputError(f"{where}: dtype {dtype!r} is not one of {', '.join(BOX_DTYPES)}")
    if not isinstance(shape, list) or not shape or not all(isinstance(d, int) and not isinstance(d, bool)
                                                           and d >= 1 for d in shape):
        raise SLILInputError(f"{where}: shape {shape!r:.40} is not a list of positive integers")
    size = math.prod(shape)
    if size > MAX_SPACE_ELEMENTS:
        raise SLILInputError(f"{where}: shape {shape} has {size} elements (at most {MAX_SPACE_ELEMENTS})")
    bounds = []
    for name in ("low", "high"):
        values = description.get(name)
        if not isinstance(values, list) or len(values) != size:
            raise SLILInputError(f"{where}: {name} must list {size} numbers")
        numbers = [_number(v, f"{where}.{name}") for v in values]
        try:
            bounds.append(np.asarray(numbers, dtype=np.float64 if dtype.startswith("float") else np.int64)
                          .astype(dtype).reshape(shape))
        except (OverflowError, ValueError):
            raise SLILInputError(f"{where}: {name} does not fit dtype {dtype}") from None
    return spaces.Box(low=bounds[0], high=bounds[1], shape=tuple(shape), dtype=np.dtype(dtype))


# ----------------------------------------------------------------------------------------------- describing
def saved_attributes(model, exclude: Optional[Iterable[str]] = None,
                     include: Optional[Iterable[str]] = None) -> Dict[str, Any]:
    """The attributes SB3's ``save`` puts in ``data`` (the same exclusions, in the same order)."""
    data = model.__dict__.copy()
    excluded = set(exclude or ()).union(model._excluded_save_params())
    if include is not None:
        excluded = excluded.difference(include)
    state_dicts, torch_variables = model._get_torch_save_params()
    excluded.update(name.split(".")[0] for name in [*state_dicts, *torch_variables])
    for name in excluded:
        data.pop(name, None)
    return data


def describe_model(model, exclude: Optional[Iterable[str]] = None,
                   include: Optional[Iterable[str]] = None) -> Dict[str, Any]:
    """The plain-JSON description of ``model`` that :func:`load_model` rebuilds it from.

    :raises Undescribable: for a setting plain JSON cannot describe (the message names it).
    """
    data = saved_attributes(model, exclude, include)
    policy_name = _qualname(model.policy_class)
    if policy_name not in policy_classes():
        raise Undescribable(f"policy {policy_name} is not one of {', '.join(sorted(policy_classes()))}")
    kwargs, kwarg_classes, allowed = {}, {}, policy_kwarg_classes()
    for key, value in dict(data.get("policy_kwargs") or {}).items():
        if key == "device":
            continue  # SB3's load drops it too: the loading call says where the model runs
        if isinstance(value, type):
            name = _qualname(value)
            if name not in allowed.get(key, {}):
                raise Undescribable(f"policy_kwargs[{key!r}] is {name}, not an allow-listed class")
            kwarg_classes[key] = name
        else:
            kwargs[key] = _plain(value, f"policy_kwargs[{key!r}]")
    attributes, attribute_classes, class_lists = {}, {}, _attribute_classes()
    schedules: Dict[str, Dict[str, float]] = {}
    for name, value in data.items():
        if name in OWN_FIELDS or name in RUNTIME_STATE or name in DERIVED:
            continue
        if isinstance(value, type):
            qualified = _qualname(value)
            if qualified not in class_lists.get(name, {}):
                raise Undescribable(f"attribute {name} is {qualified}, not an allow-listed class")
            attribute_classes[name] = qualified
            continue
        if callable(value):
            schedule = describe_schedule(value)
            if schedule is None:
                raise Undescribable(f"attribute {name} is a schedule that is neither constant nor linear "
                                    f"({value!r:.60})")
            if schedule["schedule"] == "constant":
                attributes[name] = schedule["value"]  # _setup_model wraps it into the same constant schedule
            else:
                schedules[name] = schedule
            continue
        if name == "train_freq":
            value = _encode_train_freq(value)
        attributes[name] = _plain(value, f"attribute {name}")
    state_dicts, torch_variables = model._get_torch_save_params()
    import stable_baselines3

    return {
        "format": FORMAT, "version": FORMAT_VERSION, "describable": True,
        "algorithm": type(model).__name__, "stable_baselines3": stable_baselines3.__version__,
        "policy_class": policy_name, "policy_kwargs": kwargs, "policy_kwargs_classes": kwarg_classes,
        "observation_space": describe_space(model.observation_space, "observation_space"),
        "action_space": describe_space(model.action_space, "action_space"),
        "attributes": attributes, "attribute_classes": attribute_classes, "schedules": schedules,
        "state_dicts": list(state_dicts), "torch_variables": list(torch_variables),
    }


def _undescribable(model, reason: str) -> Dict[str, Any]:
    return {"format": FORMAT, "version": FORMAT_VERSION, "describable": False,
            "algorithm": type(model).__name__, "reason": reason}


def with_description(zip_bytes: bytes, description: Dict[str, Any]) -> bytes:
    """An SB3 zip with :data:`SAFE_MEMBER` set to ``description``; every other member is copied byte for byte."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(zip_bytes)) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            if info.filename != SAFE_MEMBER:
                target.writestr(info, source.read(info.filename))
        # a fixed timestamp: describing the same model twice gives the same bytes
        info = zipfile.ZipInfo(SAFE_MEMBER, date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        target.writestr(info, json.dumps(description, indent=1, allow_nan=False) + "\n")
    return out.getvalue()


def save_model(model, path: PathOrFile, exclude: Optional[Iterable[str]] = None,
               include: Optional[Iterable[str]] = None, save=None) -> None:
    """Save ``model`` as SB3 does, plus its plain-JSON description, in one atomic replace of ``path``.

    :param path: as SB3's ``save`` (a path without suffix gets ``.zip``; a writable file object too).
    :param save: the SB3 ``save`` to call (``save(file, exclude=..., include=...)``); default ``model.save``.
        A subclass that overrides ``save`` with this function passes its parent's.
    """
    buffer = io.BytesIO()
    (save or model.save)(buffer, exclude=exclude, include=include)
    try:
        description = describe_model(model, exclude, include)
    except Undescribable as exc:
        warnings.warn(f"saving {type(model).__name__} without a safe description, so it cannot be loaded with "
                      f"safe=True: {exc}", stacklevel=3)
        description = _undescribable(model, str(exc))
    payload = with_description(buffer.getvalue(), description)
    if isinstance(path, io.IOBase):
        path.write(payload)
        return
    target = Path(path)
    if target.suffix == "":
        target = Path(f"{target}.zip")  # SB3's own rule for a path without suffix
    with atomic_path(target) as tmp:
        tmp.write_bytes(payload)


# -------------------------------------------------------------------------------------------------- loading
def _zip_name(path: PathOrFile) -> PathOrFile:
    if isinstance(path, (str, Path)):
        path = Path(path)
        if not path.exists() and path.suffix == "" and Path(f"{path}.zip").exists():
            return Path(f"{path}.zip")  # SB3's load tries the .zip name too
    return path


def _ends_with_its_directory(path: PathOrFile) -> bool:
    """Whether the file ends where its zip end record (and that record's comment) ends.  A zip cut short loses
    that record; zipfile then searches backwards and may find the record of a zip stored *inside* it (SB3's
    ``.pth`` members are zips), opening a cut file as if it were whole."""
    if isinstance(path, (str, Path)):
        with open(path, "rb") as f:
            f.seek(0, io.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - (1 << 16) - 22))
            tail = f.read()
    else:
        position = path.tell()
        path.seek(0, io.SEEK_END)
        size = path.tell()
        path.seek(max(0, size - (1 << 16) - 22))
        tail = path.read()
        path.seek(position)
    at = tail.rfind(b"PK\x05\x06")
    while at >= 0:
        if at + 22 <= len(tail) and at + 22 + int.from_bytes(tail[at + 20:at + 22], "little") == len(tail):
            return True
        at = tail.rfind(b"PK\x05\x06", 0, at)
    return False


@contextlib.contextmanager
def open_zip(path: PathOrFile) -> Iterator[zipfile.ZipFile]:
    """``zipfile.ZipFile(path)``, where a missing file, and a damaged one (cut short, corrupt) met while opening
    or reading it, raise one line naming the file instead of zipfile's or zlib's own error."""
    if isinstance(path, (str, Path)) and not Path(path).is_file():
        raise SLILInputError(f"{path}: no such file")
    if not _ends_with_its_directory(path):
        raise SLILInputError(f"{path}: the file is damaged (cut short or corrupt) or not a zip file (no zip end "
                             f"record at its end)")
    try:
        with zipfile.ZipFile(path) as archive:
            yield archive
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise SLILInputError(f"{path}: the file is damaged (cut short or corrupt) or not a zip file "
                             f"({exc!s:.80})") from None


def read_json_member(archive: zipfile.ZipFile, path: PathOrFile, member: str, max_bytes: int) -> Any:
    """The JSON of ``member`` of an open zip, refused in one line naming ``path`` when it is larger than
    ``max_bytes`` (what a file can make a load allocate) or not JSON."""
    if archive.getinfo(member).file_size > max_bytes:
        raise SLILInputError(f"{path}: {member} is larger than {max_bytes} bytes")
    try:
        return json.loads(archive.read(member))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SLILInputError(f"{path}: {member} is not JSON ({exc})") from None


def read_description(path: PathOrFile) -> Dict[str, Any]:
    """The checked header of ``path``'s :data:`SAFE_MEMBER` (the rest is checked as the model is built)."""
    path = _zip_name(path)
    with open_zip(path) as archive:
        if SAFE_MEMBER not in archive.namelist():
            raise MissingDescription(path)
        description = read_json_member(archive, path, SAFE_MEMBER, MAX_DESCRIPTION_BYTES)
    if not isinstance(description, dict) or description.get("format") != FORMAT:
        raise SLILInputError(f"{path}: {SAFE_MEMBER} is not an sb3_slil description")
    if description.get("version") != FORMAT_VERSION:
        raise SLILInputError(f"{path}: {SAFE_MEMBER} has format version {description.get('version')!r}, this "
                             f"sb3_slil reads version {FORMAT_VERSION}")
    if description.get("describable") is not True:
        raise SLILInputError(f"{path}: saved with settings that plain JSON cannot describe, so it cannot be "
                             f"loaded safely ({description.get('reason')!s:.200})")
    return description


def _field(description: Dict[str, Any], name: str, kind: type, path) -> Any:
    value = description.get(name)
    if not isinstance(value, kind):
        raise SLILInputError(f"{path}: {SAFE_MEMBER} field {name!r} is not a {kind.__name__}")
    return value


def _field_or_empty(description: Dict[str, Any], name: str, path) -> Dict[str, Any]:
    """An optional object field (absent from zips written before it was added)."""
    return {} if name not in description else _field(description, name, dict, path)


def _classes(description: Dict[str, Any], name: str, allowed: Dict[str, Dict[str, type]], path) -> Dict[str, type]:
    out = {}
    for key, qualified in _field(description, name, dict, path).items():
        if qualified not in allowed.get(key, {}):
            raise SLILInputError(f"{path}: {name}[{key!r}] = {qualified!r:.80} is not an allow-listed class")
        out[key] = allowed[key][qualified]
    return out


def _read_tensors(path, names: List[str], device) -> Dict[str, Any]:
    """``name -> torch.load(name.pth, weights_only=True)``: tensors and plain containers only, no code."""
    out = {}
    with open_zip(path) as archive:
        members = set(archive.namelist())
        for name in names:
            member = f"{name}.pth"
            if member not in members:
                raise SLILInputError(f"{path}: member {member} is missing")
            try:
                out[name] = th.load(io.BytesIO(archive.read(member)), map_location=device, weights_only=True)
            except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise SLILInputError(f"{path}: {member} is not a plain tensor file ({first:.200})") from None
    return out


def load_model(cls: Type, path: PathOrFile, env=None, device: Union[th.device, str] = "auto",
               force_reset: bool = True, custom_objects: Optional[Dict[str, Any]] = None, **kwargs):
    """Rebuild a ``cls`` model from ``path``'s plain-JSON description and weights, unpickling nothing.

    The steps are those of SB3's ``BaseAlgorithm.load``, with the description in place of ``data``.

    :param cls: the algorithm class (``SLIL``, ``PPO``, sb3-contrib's ``TRPO``); it must be the one saved.
    :param path: the zip (a path; without suffix, ``.zip`` is tried too; or a readable binary file object).
    :param env: as SB3's ``load``: checked against the described spaces; None for prediction only.
    :param device: where the model runs.
    :param force_reset: as SB3's ``load``.
    :param custom_objects: as SB3's ``load``: saved attributes replaced by these values (``lr_schedule``, which
        ``_setup_model`` derives, is skipped).
    :param kwargs: attributes to set on the model before it is set up (as SB3's ``load``), e.g. SLIL's
        ``demonstrations=`` and ``flow=``.
    :raises SLILInputError: one line naming the file and what is wrong with it.
    """
    from stable_baselines3.common.save_util import recursive_setattr
    from stable_baselines3.common.utils import check_for_correct_spaces, get_device

    path = _zip_name(path)
    if isinstance(path, io.IOBase):
        path = io.BytesIO(path.read())  # read twice below (description, then weights)
    description = read_description(path)
    algorithm = description.get("algorithm")
    if algorithm != cls.__name__:
        raise SLILInputError(f"{path}: holds a {algorithm!s:.40} model, not {cls.__name__}")
    policy_name = _field(description, "policy_class", str, path)
    if policy_name not in policy_classes():
        raise SLILInputError(f"{path}: policy {policy_name!r:.80} is not one of "
                             f"{', '.join(sorted(policy_classes()))}")
    policy_kwargs = dict(_field(description, "policy_kwargs", dict, path))
    policy_kwargs.update(_classes(description, "policy_kwargs_classes", policy_kwarg_classes(), path))
    if "policy_kwargs" in kwargs and kwargs["policy_kwargs"] != policy_kwargs:
        raise SLILInputError(f"{path}: policy_kwargs={kwargs['policy_kwargs']} differ from the saved "
                             f"{policy_kwargs}")
    data: Dict[str, Any] = dict(_field(description, "attributes", dict, path))
    data.update(_classes(description, "attribute_classes", _attribute_classes(), path))
    for name, schedule in _field_or_empty(description, "schedules", path).items():
        data[name] = build_schedule(schedule, f"{path}: schedule {name}")
    if "train_freq" in data:
        data["train_freq"] = _decode_train_freq(data["train_freq"], path)
    data["policy_kwargs"] = policy_kwargs
    data.update({k: v for k, v in (custom_objects or {}).items() if k not in DERIVED})
    data["observation_space"] = build_space(description.get("observation_space"), f"{path}: observation_space")
    data["action_space"] = build_space(description.get("action_space"), f"{path}: action_space")
    state_dicts = _field(description, "state_dicts", list, path)
    torch_variables = _field(description, "torch_variables", list, path)
    if not all(isinstance(name, str) for name in [*state_dicts, *torch_variables]):
        raise SLILInputError(f"{path}: state_dicts and torch_variables must list names")

    if env is not None:
        env = cls._wrap_env(env, data.get("verbose", 0))
        check_for_correct_spaces(env, data["observation_space"], data["action_space"])
        data["n_envs"] = env.num_envs
    model = cls(policy=policy_classes()[policy_name], env=env, device=device, _init_setup_model=False)
    # Only attributes the class itself sets up may come from the file: a file cannot add names of its own (or
    # replace the env, the policy, the device, or the rollout state a reset env restarts).
    settable = (set(model.__dict__) | {"n_envs", "observation_space", "action_space"}) \
        - set(model._excluded_save_params()) - set(RUNTIME_STATE) - set(DERIVED) - {"policy_class"}
    foreign = sorted(set(data) - settable)
    if foreign:
        raise SLILInputError(f"{path}: {SAFE_MEMBER} sets attributes {cls.__name__} does not have: "
                             f"{', '.join(foreign)[:200]}")
    if env is not None and force_reset:
        data["_last_obs"] = None  # as SB3's load: the env is reset before training
    model.__dict__.update(data)
    model.__dict__.update(kwargs)
    try:
        check_settings(model)
    except SLILInputError as exc:
        raise SLILInputError(f"{path}: {exc}") from None
    try:
        model._setup_model()
    except (TypeError, ValueError, AssertionError) as exc:
        if isinstance(exc, SLILInputError):
            raise
        raise SLILInputError(f"{path}: the described model cannot be built ({exc!s:.200})") from None
    expected_dicts, expected_vars = model._get_torch_save_params()
    # every state dict, or (a zip stripped for prediction, see strip_optimizers) every one but the optimizers'
    without_optimizers = sorted(d for d in expected_dicts if not d.endswith("optimizer"))
    if sorted(state_dicts) not in (sorted(expected_dicts), without_optimizers) \
            or not set(torch_variables) <= set(expected_vars):
        raise SLILInputError(f"{path}: weights {state_dicts} / {torch_variables} are not the ones "
                             f"{cls.__name__} has ({expected_dicts} / {expected_vars})")
    device = get_device(device)
    params = _read_tensors(path, state_dicts, device)
    try:
        model.set_parameters(params, exact_match=sorted(state_dicts) == sorted(expected_dicts), device=device)
    except (RuntimeError, ValueError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise SLILInputError(f"{path}: the weights do not fit the described policy ({first:.200})") from None
    if torch_variables:
        variables = _read_tensors(path, ["pytorch_variables"], device)["pytorch_variables"]
        if not isinstance(variables, dict) or not all(isinstance(variables.get(n), th.Tensor)
                                                      for n in torch_variables):
            raise SLILInputError(f"{path}: pytorch_variables.pth lacks the tensors {torch_variables}")
        for name in torch_variables:
            recursive_setattr(model, f"{name}.data", variables[name].data)
    if model.use_sde:
        model.policy.reset_noise()
    return model


def check_settings(model) -> None:
    """Run ``model._check_settings()`` where its class has one: the argument checks its constructor runs, for a
    model whose attributes came from a file (neither SB3's ``load`` nor :func:`load_model` calls ``__init__``)."""
    check = getattr(model, "_check_settings", None)
    if check is not None:
        check()


class SafeSaveLoad:
    """For an SB3 algorithm class (listed before the algorithm among its bases): ``save`` writes the plain-JSON
    description too (:func:`save_model`), and ``load`` rebuilds from it, unpickling nothing, unless told
    ``safe=False``.  Both loads put the settings through the class's ``_check_settings``, as its constructor does.
    """

    def save(self, path, exclude: Optional[Iterable[str]] = None, include: Optional[Iterable[str]] = None) -> None:
        """SB3's zip plus the plain-JSON description, written in one atomic replace."""
        save_model(self, path, exclude, include, save=super().save)

    @classmethod
    def load(cls, path, env=None, device: Union[th.device, str] = "auto", custom_objects=None,
             print_system_info: bool = False, force_reset: bool = True, safe: bool = True, **kwargs):
        """Rebuild a saved model from its zip's plain-JSON description and weights (:func:`load_model`).

        :param safe: ``True`` (the default) unpickles nothing and refuses, in one line, a zip without a
            description.  WARNING: ``safe=False`` is SB3's own load, which unpickles the zip's ``data`` member and
            so runs whatever code a tampered file carries: only for files you made or trust.
        :param custom_objects: as SB3's ``load``: saved attributes to replace (RL-Zoo's ``enjoy`` passes some).
        :param print_system_info: as SB3's ``load`` (pickled load only).
        :param kwargs: attributes set before the model is set up (as SB3's ``load``), e.g. ``demonstrations=``.
        """
        if safe:
            return load_model(cls, path, env=env, device=device, force_reset=force_reset,
                              custom_objects=custom_objects, **kwargs)
        model = super().load(path, env=env, device=device, custom_objects=custom_objects,
                             print_system_info=print_system_info, force_reset=force_reset, **kwargs)
        check_settings(model)
        return model


def strip_optimizers(source: PathOrFile, target: Union[str, Path]) -> None:
    """Write ``source``'s zip to ``target`` without its optimizers' state (``*optimizer.pth`` members), for a model
    that is only used to predict (a bundled expert): Adam's moments are twice the size of the weights.  The
    description lists the remaining state dicts; :func:`load_model` loads such a zip with fresh optimizers."""
    with open_zip(source) as archive:
        members = {info.filename: (info, archive.read(info.filename)) for info in archive.infolist()}
    description = json.loads(members[SAFE_MEMBER][1]) if SAFE_MEMBER in members else None
    if description is None or description.get("describable") is not True:
        raise SLILInputError(f"{source}: only a zip with a safe description can be stripped of its optimizers")
    dropped = [name for name in description["state_dicts"] if name.endswith("optimizer")]
    description["state_dicts"] = [name for name in description["state_dicts"] if name not in dropped]
    description["stripped"] = dropped
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for name, (info, content) in members.items():
            if name == SAFE_MEMBER or name[: -len(".pth")] in dropped:
                continue
            archive.writestr(info, content)
        info = zipfile.ZipInfo(SAFE_MEMBER, date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        archive.writestr(info, json.dumps(description, indent=1, allow_nan=False) + "\n")
    with atomic_path(target) as tmp:
        tmp.write_bytes(out.getvalue())
