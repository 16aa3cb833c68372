"""Pieces shared by the subcommand modules of :mod:`zonojax.cli`."""

from __future__ import annotations

import argparse

from zonojax.data import HOLDOUTS  # noqa: F401 (the CLI's --holdout choices)


def model_parsers(sub, parent: str, help_text: str):
    """The sub-parsers action of ``zonojax <parent>`` (``train``, ``eval``), created on first
    use, so that several modules can add their model (``ppn``, ``esn``, ``sgan``) to it."""
    if parent not in sub.choices:
        p = sub.add_parser(parent, help=help_text)
        p.set_defaults(func=lambda args: (p.print_help(), 1)[1])
        p._zonojax_models = p.add_subparsers(dest="model", metavar="MODEL")
    return sub.choices[parent]._zonojax_models


def _int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v

    parse.__name__ = "int"  # argparse names the type in its "invalid int value" messages
    return parse


positive_int = _int_at_least(1)
"""argparse ``type=``: an integer >= 1 (argparse's error names the flag)."""

nonnegative_int = _int_at_least(0)
"""argparse ``type=``: an integer >= 0."""
