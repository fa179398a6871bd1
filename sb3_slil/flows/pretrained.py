"""Pretrained flows bundled with the package: one DCNF per task, trained on its bundled demonstrations."""

from __future__ import annotations

from pathlib import Path

from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR, slug


def pretrained_path(env_id: str) -> Path:
    return DATA_DIR / "flows" / f"{slug(env_id)}-dcnf.zip"


def load_pretrained(env_id: str, device="auto"):
    """The bundled DCNF of ``env_id`` (see ``benchmarks/train_pretrained_flows.py`` for how it was made)."""
    from sb3_slil.flows.dcnf import DCNF
    from sb3_slil.tasks import get_task

    get_task(env_id)
    path = pretrained_path(env_id)
    if not path.is_file():
        raise SLILInputError(f"no pretrained flow for {env_id}: {path} does not exist (train one with "
                             f"`python -m sb3_slil.flows train --env {env_id} --out {path}`)")
    return DCNF.load(path, device)
