"""Ship each bundled expert once, without optimizer state (issue 28, "costs a user pays").

``python benchmarks/slim_bundled_experts.py`` rewrites the package's bundled experts in place, as
``python -m sb3_slil.experts train`` now installs new ones:

- a mode that is another task's expert (``same_expert_as``: Reacher1's and Reacher2's target 0 are Reacher4's,
  HalfCheetah2's forward runner is HalfCheetah-v4's) loses its byte copy; its manifest entry points at the source;
- every zip loses its optimizers' state (``sb3_slil.common.safe_zip.strip_optimizers``): an expert only predicts,
  and Adam's moments are twice the size of the weights (the SAC Humanoid zip: 7.5 MB to 3.4 MB).

Idempotent: a second run changes nothing.  It checks that each expert predicts bitwise the same actions before and
after, and prints the sizes.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from sb3_slil.common.atomic import write_text_atomic
from sb3_slil.common.paths import DATA_DIR
from sb3_slil.common.safe_zip import SAFE_MEMBER, open_zip, strip_optimizers
from sb3_slil.experts.storage import MANIFEST, load_expert


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def _actions(folder: Path, n: int = 32) -> list:
    expert = load_expert(folder, seed=0)
    out = []
    for component in expert.components:
        space = component.model.observation_space
        obs = np.random.default_rng(0).uniform(-1, 1, size=(n, *space.shape)).astype(np.float32)
        out.append(component.model.predict(obs, deterministic=True)[0])
    return out


def main() -> None:
    root = DATA_DIR / "experts"
    before = _size(root)
    with tempfile.TemporaryDirectory() as tmp:
        reference = Path(tmp) / "experts"
        shutil.copytree(root, reference)
        for folder in sorted(p for p in root.iterdir() if (p / MANIFEST).is_file()):
            manifest = json.loads((folder / MANIFEST).read_text())
            for mode in manifest["modes"]:
                if mode.get("same_expert_as") is not None and mode.get("model") is not None:
                    for name in (mode["model"], mode.get("normalization")):
                        if name:
                            (folder / name).unlink(missing_ok=True)
                    mode["model"] = mode["normalization"] = None
            write_text_atomic(folder / MANIFEST, json.dumps(manifest, indent=2) + "\n")
            for zip_path in sorted(folder.glob("mode*.zip")):
                with open_zip(zip_path) as archive:
                    description = json.loads(archive.read(SAFE_MEMBER))
                if any(name.endswith("optimizer") for name in description["state_dicts"]):
                    strip_optimizers(zip_path, zip_path)
        for folder in sorted(p for p in root.iterdir() if (p / MANIFEST).is_file()):
            for old, new in zip(_actions(reference / folder.name), _actions(folder), strict=True):
                assert old.tobytes() == new.tobytes(), folder.name
            print(f"{folder.name}: predicts as before")
    print(f"bundled experts: {before / 2**20:.2f} MiB -> {_size(root) / 2**20:.2f} MiB")


if __name__ == "__main__":
    main()
