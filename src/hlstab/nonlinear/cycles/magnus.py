"""Batched matrix exponentials and ordered products for the Magnus integrator of
`hlstab.nonlinear.cycles.shooting` (docs/model.md section 13)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["expm_batch", "ordered_product"]

Float = NDArray[np.float64]

#: Pade [6/6] coefficients of exp (Higham 2005, table 10.4 form b_k)
_PADE6 = (1.0, 0.5, 5.0 / 44.0, 1.0 / 66.0, 1.0 / 792.0, 1.0 / 15840.0, 1.0 / 665280.0)


def expm_batch(X: Float) -> Float:
    """``exp`` of each ``X[k]`` (``k x n x n``): Pade [6/6] after scaling by ``2^-s`` so that the
    largest 1-norm is at most 1/2 (relative error below 1e-15), then ``s`` squarings.

    numpy's batched products and solves: scipy's ``expm`` on a batch is many times slower
    on a loaded machine (its BLAS threads), and a loop over the steps is a Python loop
    over grid points.
    """
    norm = float(np.abs(X).sum(axis=-2).max()) if X.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    A = X / (2.0 ** s)
    eye = np.eye(X.shape[-1])
    b = _PADE6
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (b[1] * eye + b[3] * A2 + b[5] * A4)
    V = b[0] * eye + b[2] * A2 + b[4] * A4 + b[6] * A6
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return np.asarray(E, dtype=np.float64)


def ordered_product(E: Float) -> Float:
    """``E[k-1] @ ... @ E[1] @ E[0]`` by pairwise batched products (``log2 k`` rounds)."""
    while E.shape[0] > 1:
        if E.shape[0] % 2:
            E = np.concatenate([E, np.eye(E.shape[-1])[None]])
        E = E[1::2] @ E[0::2]
    return E[0]
