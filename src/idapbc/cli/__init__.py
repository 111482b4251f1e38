"""Command-line interface."""

from idapbc.cli._main import build_parser, main

__all__ = ["build_parser", "main"]
