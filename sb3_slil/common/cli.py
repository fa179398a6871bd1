"""What every ``python -m sb3_slil.*`` command shares: one thread per job, bad input as one line, number types.

Bad input ends a command with a single ``error: ...`` line on stderr and exit status 2, whether argparse finds
it (:class:`ArgumentParser`, with the number types below) or the command does (:class:`SLILInputError`).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Callable, NoReturn


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser, but a usage error is one line (``prog: error: ...``) rather than usage text plus error.

    ``add_subparsers`` builds its sub-parsers with this class too (argparse passes ``type(self)``).
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _integer(text: str, minimum: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{text} is not {what} (must be at least {minimum})")
    return value


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1 (counts of iterations, episodes, steps, points)."""
    return _integer(text, 1, "positive")


def non_negative_int(text: str) -> int:
    """argparse type: a whole number >= 0 (seeds)."""
    return _integer(text, 0, "non-negative")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (learning rates)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text} is not a finite number above 0")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0 (noise levels)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"{text} is not a finite number of at least 0")
    return value


def run_command(command: Callable[[], None]) -> int:
    """Run ``command``; a :class:`SLILInputError` (an unknown task too) is ``error: ...`` on stderr, exit 2.

    An ``OSError`` (a folder that cannot be written, a disk that is full) is one line too, exit 1: it names the
    file at fault, and a traceback would add nothing for the person at the command line.
    """
    import torch

    from sb3_slil.common.errors import SLILInputError

    torch.set_num_threads(1)  # two jobs share this machine's two cores
    try:
        command()
    except SLILInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0
