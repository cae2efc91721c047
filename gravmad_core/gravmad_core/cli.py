"""`gravmad`: the core library's command line, a small dispatcher of command groups.

Each group lives with its package and registers itself through `add_<group>_parser(subparsers)`,
which adds its subparser and sets `func` (called with the parsed arguments).
"""

from __future__ import annotations

import argparse

from .command import run_command
from .model.cli import add_train_parser
from .viz.cli import add_viz_parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gravmad", description="GravMAD: sub-goals, GravMaps, the policy.")
    subparsers = parser.add_subparsers(dest="command", required=True)
    add_viz_parser(subparsers)
    add_train_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> None:
    run_command("gravmad", build_parser().parse_args(argv), (ValueError, OSError))


if __name__ == "__main__":
    main()
