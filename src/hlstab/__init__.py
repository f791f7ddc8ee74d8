"""hlstab: certified stability of electromagnetically suspended vehicles on flexible guideways.

The physics is specified in MODEL.md; the modules are

* :mod:`hlstab.guideway` - guideway receptance ``G0hat(s)`` (beam, rigid, lumped);
* :mod:`hlstab.suspension` - the PD-controlled magnet: steady state, impedance;
* :mod:`hlstab.characteristic` - ``chi(s) = A(s) + (p + d s) B(s)``;
* :mod:`hlstab.stability` - certified counts, eigenvalues, D-decomposition;
* :mod:`hlstab.config` - the validated configuration schema.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hlstab")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

from .api import open_result  # noqa: E402  (cheap: it imports the plotting module when called)

__all__ = ["__version__", "open_result"]
