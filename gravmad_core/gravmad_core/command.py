"""How the project's command lines end: bad input is one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import sys


def run_command(prog: str, args: argparse.Namespace, errors: tuple[type[Exception], ...]) -> None:
    """Call `args.func(args)`; an exception of `errors` prints `prog: error: ...` and exits 2,
    Ctrl-C prints `prog: interrupted` and exits 130."""
    try:
        args.func(args)
    except errors as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        sys.exit(130)
