"""Pieces shared by the subcommand modules of :mod:`zonojax.cli`."""

from __future__ import annotations

import argparse

from zonojax.data import HOLDOUTS  # noqa: F401 (the CLI's --holdout choices)
from zonojax.models import WEIGHT_SETS

WEIGHTS_HELP = ("'pretrained': the shipped PPN and ESN (zonojax/weights/); 'finetuned': ESN "
                "fine-tuned through ESN-MPC (zonojax/weights/finetuned/, written by `zonojax "
                "train esn-mpc --out zonojax/weights/finetuned`), with the pretrained PPN "
                "unless that set has its own")


def add_weights_argument(p, what: str, several: bool = False) -> None:
    """``--weights`` (one of ``zonojax.models.WEIGHT_SETS``, default ``pretrained``; with
    ``several``, one or more) on parser ``p``; ``what`` says what the networks are for."""
    p.add_argument("--weights", choices=WEIGHT_SETS, metavar="SET",
                   nargs="+" if several else None,
                   default=["pretrained"] if several else "pretrained",
                   help=f"weight set of {what} ({' | '.join(WEIGHT_SETS)}; default "
                        f"pretrained): {WEIGHTS_HELP}")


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
