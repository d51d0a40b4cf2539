"""The command line's own error type, in a module of its own so that every subcommand and
``python -m zennav`` share one class."""

from __future__ import annotations


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""
