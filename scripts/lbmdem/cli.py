"""Top-level command-line interface.

Each sub-package contributes its sub-commands through a ``register(subparsers)``
function in its own ``cli`` module; this file only lists those modules.
"""

from __future__ import annotations

import argparse
import importlib
from typing import Sequence

# Modules that provide ``register(subparsers: argparse._SubParsersAction) -> None``.
COMMAND_MODULES: tuple[str, ...] = (
    "lbmdem.templates.cli",
    "lbmdem.experiments.cli",
    "lbmdem.accuracy.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lbmdem",
        description="Tools for LBM-DEM simulations of naturally shaped grains with liggghts_lbm.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        module = importlib.import_module(name)
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)
