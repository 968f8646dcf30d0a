"""The ``mission`` subcommands of the outputs stage (export, review, report), registered on the top-level parser."""

from __future__ import annotations

import argparse


def register(sub: "argparse._SubParsersAction") -> None:
    """Add this stage's subcommands to ``mission``'s parser."""
