"""The Python way into result files: ``hlstab.open_result(path).plot(...)``.

Cheap to import: matplotlib, h5py and the plotting module load only when
:func:`open_result` is called (``import hlstab`` stays light).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .plot.plotting import SimulationData, SweepData

__all__ = ["open_result"]


def open_result(path: str | Path) -> SweepData | SimulationData:
    """Read the hlstab result file at ``path`` (a sweep or a simulation).

    Returns a :class:`hlstab.plotting.SweepData` or
    :class:`hlstab.plotting.SimulationData` (SI units throughout).  Its
    ``.plot(**options)`` returns a :class:`matplotlib.figure.Figure`, drawn
    as ``hlstab plot`` draws it and with the same options: ``speeds``,
    ``layout``, ``field``, ``axes`` and ``at``::

        import hlstab
        res = hlstab.open_result("compare.h5")
        fig = res.plot(speeds=[1.3])                          # the guideway comparison
        fig = res.plot(axes="v_ratio,guideway_model", at={"kp": 20e3, "kd": 20e3})
        fig.savefig("chart.png", dpi=200)

    A file that is not an hlstab result raises :class:`hlstab.errors.UserError`.
    """
    from .plot.plotting import open_result as _open_result

    return _open_result(path)
