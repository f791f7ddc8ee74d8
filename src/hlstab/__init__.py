"""hlstab: certified stability of electromagnetically suspended vehicles on flexible guideways.

The physics is specified in MODEL.md. The subpackages follow the flow of data:

* :mod:`hlstab.config` - the validated configuration (schema, units);
* :mod:`hlstab.model` - pure physics: guideway receptance, magnet, ``chi(s)``;
* :mod:`hlstab.linear` - certified counts, eigenvalues, D-decomposition boundaries;
* :mod:`hlstab.nonlinear` - kernel, rational fit, time-domain solvers, classification;
* :mod:`hlstab.runs` - parallel sweeps, parts store, resume;
* :mod:`hlstab.results` - result files and provenance;
* :mod:`hlstab.plot` - charts of results;
* :mod:`hlstab.cli` - the ``hlstab`` command line.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hlstab")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

from .api import open_result  # noqa: E402  (cheap: it imports the plotting module when called)

__all__ = ["__version__", "open_result"]
