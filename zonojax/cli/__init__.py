"""The ``zonojax`` command line: one entry point, one subcommand per job.

Each subcommand lives in its own module with a ``register(subparsers)`` function that adds
its parser and sets ``func``; list it in ``COMMAND_MODULES``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMAND_MODULES = [
    "zonojax.cli._demo",
    "zonojax.cli._data",
    "zonojax.cli._nets",
    "zonojax.cli._learn",
    "zonojax.cli._fullorder",
    "zonojax.cli._navigate",
    "zonojax.cli._sgan",
    "zonojax.cli._plan",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="zonojax",
        description="Zonotope networks and MPC for bipedal social navigation.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    command = " ".join(c for c in (args.command, getattr(args, "model", None)) if c)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:  # bad input: a clear message, no traceback
        return _error(command, err)
    except OSError as err:
        # a path the user gave that cannot be read or written (a directory, no permission,
        # ...): the OS names it. Errors without a file name are not about the user's input.
        if err.filename is None:
            raise
        return _error(command, err)


def _error(command: str, err: Exception) -> int:
    if isinstance(err, OSError) and err.filename is not None and err.strerror:
        names = [str(err.filename)] + ([str(err.filename2)] if err.filename2 else [])
        msg = f"{err.strerror}: " + " -> ".join(repr(n) for n in names)
    else:
        msg = str(err)
    print(f"zonojax {command}: error: {msg}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
