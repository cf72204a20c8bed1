"""Argument types shared by the ``quadfibs`` commands and the study scripts.

argparse reports a bad value as ``argument --NAME: …`` and exits 2, before any work.
"""

from __future__ import annotations

import argparse


def positive_int(text: str) -> int:
    """An integer >= 1 from a command-line argument."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is invalid; valid: an integer >= 1")
    return value
