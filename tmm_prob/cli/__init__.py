"""The ``tmm-prob`` command: parses arguments and calls library functions, nothing more.

Each sub-command lives in its own module of this package and provides
``register(subparsers)``, which adds its parser and sets ``func`` to the
function that runs it.  Known errors (:class:`~tmm_prob.errors.TmmProbError`,
bad arguments, a file that cannot be read or written) end in a one-line message and exit code 1
(2 for usage, 130 for Ctrl-C); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from ..errors import TmmProbError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: Sub-command modules, in the order ``--help`` lists them.
COMMAND_MODULES = ["demo", "run", "ablation", "sweep", "simulate", "belief", "assist", "bag"]


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="tmm-prob",
        description="Probabilistic inference of a person's world belief from a following robot.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    parser.add_argument("--progress", choices=("auto", "always", "never"), default="auto",
                        help="progress bars: auto = only on a terminal (default), always (e.g. into a log), never")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tmm-prob`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from . import common

    common.PROGRESS = args.progress
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except TmmProbError as exc:
        print(f"tmm-prob {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a file or folder that cannot be read or written: one line, no traceback
        where = f": {exc.filename}" if exc.filename else ""
        print(f"tmm-prob {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"tmm-prob {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
