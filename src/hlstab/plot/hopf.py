"""The chart of a Hopf result (docs/model.md section 11): the cubic coefficient ``ell`` of
each Hopf point against the free gain of the query (or the speed), marked by criticality.

Drawn from arrays (no result class, no physics): filled markers where the cycle's
stability follows from ``ell`` alone, hollow where the equilibrium has other unstable
eigenvalues (the cycle is not stable), grey crosses where the criticality is undetermined.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from .draw import SUBCRITICAL
from .style import V_LABEL, new_figure

__all__ = ["hopf_figure"]

#: x axis label and display factor of the free coordinate of a query
X_AXES = {"kp": (r"$K_p$ (kV/m)", 1e-3), "kd": (r"$K_d$ (kV s/m)", 1e-3), "v_ratio": (V_LABEL, 1.0)}


def hopf_figure(axis: tuple[str, NDArray[np.float64]], ell: NDArray[np.float64],
                criticality: NDArray[np.int8], others: NDArray[np.int8], title: str) -> Figure:
    """``ell`` (1/(s m^2), symmetric-log axis) of each point at ``axis = (name, x)`` (``x`` in
    SI, ``name`` one of `X_AXES`); ``criticality`` -1/+1/0, ``others`` the other unstable
    eigenvalues (-1 not certified).  Points are tagged ``gid`` ``"super"``, ``"sub"``,
    ``"undetermined"``."""
    x_name, x = axis
    label, factor = X_AXES[x_name]
    fig = new_figure(6.4, 3.6)
    ax = fig.add_subplot()
    xs = np.asarray(x, dtype=float) * factor
    ell = np.asarray(ell, dtype=float)
    crit = np.asarray(criticality, dtype=int)
    alone = np.asarray(others) == 0
    styles = {-1: ("super", "black"), 1: ("sub", SUBCRITICAL)}
    for code, (name, colour) in styles.items():
        for certain in (True, False):
            keep = (crit == code) & (alone == certain)
            if keep.any():
                ax.plot(xs[keep], ell[keep], "o", ms=6, mec=colour, mew=1.2,
                        mfc=colour if certain else "none", ls="none", gid=name, zorder=3)
    undetermined = crit == 0
    if undetermined.any():
        y = np.where(np.isfinite(ell[undetermined]), ell[undetermined], 0.0)
        ax.plot(xs[undetermined], y, "x", color="0.45", ms=6, ls="none", gid="undetermined")
    finite = np.abs(ell[np.isfinite(ell) & (ell != 0)])
    ax.set_yscale("symlog", linthresh=float(finite.min()) if finite.size else 1.0)
    ax.axhline(0.0, color="0.6", lw=0.7, zorder=1)
    ax.set_xlabel(label)
    ax.set_ylabel(r"$\ell$ (1/(s m$^2$))")
    ax.set_title(title, fontsize="small")
    if xs.size == 0:
        ax.text(0.5, 0.5, "no Hopf point", transform=ax.transAxes, ha="center", va="center")
    handles = [
        Line2D([], [], marker="o", ls="none", color="black", label="super-critical (stable cycle)"),
        Line2D([], [], marker="o", ls="none", color=SUBCRITICAL, label="sub-critical"),
        Line2D([], [], marker="o", ls="none", mfc="none", mec="black",
               label="other unstable eigenvalues (or not certified): cycle not stable"),
        Line2D([], [], marker="x", ls="none", color="0.45", label="undetermined"),
    ]
    ax.legend(handles=handles, fontsize="x-small", loc="best")
    return fig
