"""Pieces shared by the subcommand modules of :mod:`zonojax.cli`."""

from __future__ import annotations


def model_parsers(sub, parent: str, help_text: str):
    """The sub-parsers action of ``zonojax <parent>`` (``train``, ``eval``), created on first
    use, so that several modules can add their model (``ppn``, ``esn``, ``sgan``) to it."""
    if parent not in sub.choices:
        p = sub.add_parser(parent, help=help_text)
        p.set_defaults(func=lambda args: (p.print_help(), 1)[1])
        p._zonojax_models = p.add_subparsers(dest="model", metavar="MODEL")
    return sub.choices[parent]._zonojax_models
