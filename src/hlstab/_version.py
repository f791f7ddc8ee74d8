"""The package version: the one place it is written (``pyproject.toml`` reads it from here,
so that ``import hlstab`` does not pay for ``importlib.metadata``, ~50 ms)."""

__version__ = "0.1.0"
