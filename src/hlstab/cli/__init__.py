"""The command-line interface: the only place that knows flags, files and exit codes."""

from .app import app, main

__all__ = ["app", "main"]
