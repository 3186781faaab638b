"""Argument types and the parser class shared by every ``isac-cosim`` subcommand (``cli.py``, ``recording/cli.py``,
``experiments/cli.py``): a bad argument is one line naming it, exit code 2."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NoReturn


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (argparse's own exit code 2, no usage block)."""

    def error(self, message: str) -> NoReturn:
        """Exit with code 2 and one line ``PROG: error: MESSAGE`` on stderr (no usage block)."""
        self.exit(2, f"{self.prog}: error: {message}\n")


def split_csv(text: str | None) -> list[str] | None:
    """'a,b,,c' → ['a', 'b', 'c']; None or '' → None."""
    return [p for p in text.split(",") if p] if text else None


def positive_number(unit: str) -> Callable[[str], float]:
    """An argparse ``type`` accepting a positive number of ``unit`` (clear message otherwise)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number of {unit}, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"expected a positive number of {unit}, got {text!r}")
        return v

    return parse


def non_negative_int(text: str) -> int:
    """An argparse ``type`` for seeds and counts that may be 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v
