"""The flow zip: ``metadata.json`` (format, variant, architecture, solver, checksums, versions) and
``weights.safetensors`` (network weights and the standardization statistics).

Loading reads only those two members, refuses anything else in the archive, checks the format version, sizes,
the weights' SHA-256 and every tensor's name and shape against the architecture the metadata describes, and only
then builds the flow.  Nothing is ever unpickled.  Saving writes a temporary file and ``os.replace``s it.
"""

from __future__ import annotations

import hashlib
import json
import platform
import zipfile
from pathlib import Path
from typing import Dict, Union

import torch
from safetensors.torch import load as load_safetensors
from safetensors.torch import save as save_safetensors

from sb3_slil.common.atomic import atomic_path
from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows.cnf import SolverConfig

FORMAT = "sb3_slil.flow"
FORMAT_VERSION = 1
METADATA, WEIGHTS = "metadata.json", "weights.safetensors"
MAX_METADATA_BYTES = 1 << 20
MAX_WEIGHTS_BYTES = 512 << 20


class FlowFileError(SLILInputError):
    """A flow zip that cannot be trusted or does not fit; the message names the file and what is wrong."""


def _library_versions() -> Dict[str, str]:
    import numpy
    import safetensors
    import torchdiffeq

    import sb3_slil

    return {"sb3_slil": sb3_slil.__version__, "torch": torch.__version__, "torchdiffeq": torchdiffeq.__version__,
            "safetensors": safetensors.__version__, "numpy": numpy.__version__,
            "python": platform.python_version()}


def _tensors(flow) -> Dict[str, torch.Tensor]:
    tensors = {f"net.{k}": v.detach().cpu().contiguous() for k, v in flow.func.net.state_dict().items()}
    tensors["standardization.mean"] = flow.mean.detach().cpu().contiguous()
    tensors["standardization.std"] = flow.std.detach().cpu().contiguous()
    return tensors


def save_flow(flow, path: Union[str, Path]) -> None:
    weights = save_safetensors(_tensors(flow))
    metadata = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "variant": flow.variant,
        "architecture": {"dim": flow.dim, "hidden_dims": list(flow.hidden_dims),
                         "context_dim": flow.func.net.context_dim, "layer": "concat_squash", "activation": "tanh"},
        "solver": flow.solver.to_dict(), "train_divergence": flow.train_divergence,
        "sigma_start": flow.sigma_start, "seed": flow.seed,
        "tensors": {name: list(t.shape) for name, t in _tensors(flow).items()},
        "checksums": {WEIGHTS: hashlib.sha256(weights).hexdigest()},
        "library_versions": _library_versions(), "training": flow.training_summary,
        "calibration": flow.calibration,
        "extra": flow.extra_metadata,
    }
    with atomic_path(path, suffix=".zip") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(METADATA, json.dumps(metadata, indent=2))
            archive.writestr(WEIGHTS, weights)


def read_flow_file(path: Union[str, Path]):
    """(metadata, tensors) of a flow zip, every check passed; raises :class:`FlowFileError` otherwise."""
    path = Path(path)
    if not path.is_file():
        raise FlowFileError(f"{path}: no such flow file")
    try:
        with zipfile.ZipFile(path) as archive:
            members = {info.filename: info for info in archive.infolist()}
            unknown = sorted(set(members) - {METADATA, WEIGHTS})
            if unknown:
                raise FlowFileError(f"{path}: unexpected member {unknown[0]!r} in flow zip (only {METADATA} and "
                                    f"{WEIGHTS} are allowed)")
            for name, limit in ((METADATA, MAX_METADATA_BYTES), (WEIGHTS, MAX_WEIGHTS_BYTES)):
                if name not in members:
                    raise FlowFileError(f"{path}: member {name} is missing")
                if members[name].file_size > limit:
                    raise FlowFileError(f"{path}: member {name} is {members[name].file_size} bytes, over the "
                                        f"{limit}-byte limit")
            metadata_bytes = archive.read(METADATA)
            weights = archive.read(WEIGHTS)
    except FlowFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, zipfile.LargeZipFile) as exc:
        raise FlowFileError(f"{path}: not a readable flow zip ({type(exc).__name__}: {exc})") from None
    try:
        metadata = json.loads(metadata_bytes)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FlowFileError(f"{path}: {METADATA} is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise FlowFileError(f"{path}: not a sb3_slil flow (format field is {metadata.get('format')!r})"
                            if isinstance(metadata, dict) else f"{path}: {METADATA} is not an object")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise FlowFileError(f"{path}: format_version {metadata.get('format_version')!r}, this sb3_slil reads "
                            f"{FORMAT_VERSION}")
    expected_sum = metadata.get("checksums", {}).get(WEIGHTS)
    if hashlib.sha256(weights).hexdigest() != expected_sum:
        raise FlowFileError(f"{path}: checksum of {WEIGHTS} does not match the metadata")
    try:
        tensors = load_safetensors(weights)
    except Exception as exc:  # safetensors raises its own error types on malformed headers
        raise FlowFileError(f"{path}: {WEIGHTS} is not a safetensors file ({exc})") from None
    return metadata, tensors


def _check_architecture(path: Path, metadata: Dict, tensors: Dict[str, torch.Tensor], flow) -> None:
    expected = {f"net.{k}": tuple(v.shape) for k, v in flow.func.net.state_dict().items()}
    expected["standardization.mean"] = expected["standardization.std"] = (flow.dim,)
    missing = sorted(set(expected) - set(tensors))
    extra = sorted(set(tensors) - set(expected))
    if missing or extra:
        name = (missing or extra)[0]
        problem = "missing" if missing else "not part of this architecture"
        raise FlowFileError(f"{path}: tensor {name!r} is {problem}")
    for name, shape in expected.items():
        if tuple(tensors[name].shape) != shape:
            raise FlowFileError(f"{path}: tensor {name!r} has shape {tuple(tensors[name].shape)}, the "
                                f"architecture in {METADATA} needs {shape}")
        if tensors[name].dtype != torch.float32:
            raise FlowFileError(f"{path}: tensor {name!r} has dtype {tensors[name].dtype}, expected float32")
        if not torch.isfinite(tensors[name]).all():
            raise FlowFileError(f"{path}: tensor {name!r} holds NaN or inf")


def load_flow(path: Union[str, Path], device="auto"):
    from sb3_slil.flows.dcnf import DCNF

    path = Path(path)
    metadata, tensors = read_flow_file(path)
    try:
        arch = metadata["architecture"]
        flow = DCNF(int(arch["dim"]), variant=metadata["variant"], hidden_dims=arch["hidden_dims"],
                    sigma_start=float(metadata["sigma_start"]), solver=SolverConfig(**metadata["solver"]),
                    train_divergence=metadata["train_divergence"], device="cpu", seed=int(metadata["seed"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise FlowFileError(f"{path}: metadata does not describe a flow ({type(exc).__name__}: {exc})") from None
    _check_architecture(path, metadata, tensors, flow)
    flow.func.net.load_state_dict({k[len("net."):]: v for k, v in tensors.items() if k.startswith("net.")})
    flow.mean, flow.std = tensors["standardization.mean"].clone(), tensors["standardization.std"].clone()
    flow.training_summary = metadata.get("training", {})
    flow.calibration = metadata.get("calibration")
    flow.extra_metadata = metadata.get("extra") or {}
    flow.metadata = metadata
    from stable_baselines3.common.utils import get_device

    flow.device = get_device(device)
    flow.func.to(flow.device)
    flow.mean, flow.std = flow.mean.to(flow.device), flow.std.to(flow.device)
    return flow
