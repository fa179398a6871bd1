"""What every ``python -m sb3_slil.*`` command shares: one thread per job, and bad input as one line."""

from __future__ import annotations

import sys
from typing import Callable


def run_command(command: Callable[[], None]) -> int:
    """Run ``command``; a :class:`SLILInputError` (an unknown task too) is ``error: ...`` on stderr, exit 2."""
    import torch

    from sb3_slil.common.errors import SLILInputError

    torch.set_num_threads(1)  # two jobs share this machine's two cores
    try:
        command()
    except SLILInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
