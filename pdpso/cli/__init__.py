"""The ``pdpso`` command line."""

from pdpso.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
