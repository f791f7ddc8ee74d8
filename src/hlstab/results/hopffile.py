"""Hopf files (``kind = "hopf"``): the layout `HopfResult.to_hdf5` writes, and the reader
that validates it (docs/model.md section 11).

Root attributes: the provenance (`hlstab.results.io.provenance`), ``query``, ``c_cr``
(m/s), ``R`` (ohm), ``kp_min`` (V/m), ``guideway_model``, ``fixed`` and ``overrides``
(JSON), ``v_ratio_range`` (JSON, ``null`` for a line query) and ``attribute_units``.
Datasets along dim ``point``: `DATASETS`.  Several magnets (docs/model.md section 14) add the
root attributes ``magnets`` (JSON positions, m) and ``body``, and the dataset ``gap_shape``
(dims ``point, magnet``: each point's gap null vector, largest component 1); a one-magnet
file has none of them.  Anything else is refused on reading.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import UserError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .hopf import HopfResult

__all__ = ["DATASETS", "ROOT_ATTRIBUTES", "read_hopf_file", "write_hopf_file"]

#: name -> (units, dtype kind, description) of the datasets along ``point``
DATASETS: dict[str, tuple[str, str, str]] = {
    "v_ratio": ("1", "f", "speed v / c_cr of the point"),
    "v": ("m/s", "f", "speed v of the point"),
    "kp": ("V/m", "f", "proportional gain Kp at the Hopf point"),
    "kd": ("V*s/m", "f", "derivative gain Kd at the Hopf point"),
    "omega": ("rad/s", "f", "frequency of the crossing pair s = +-i omega"),
    "c1": ("1/(s*m^2)", "c", "first Lyapunov coefficient of the normal form (r_delta = 1)"),
    "ell": ("1/(s*m^2)", "f", "cubic coefficient ell = Re(c1)/4 of dA/dt = mu A + ell A^3"),
    "dlam_dkp": ("1/s/(V/m)", "c", "d lambda / dKp of the crossing eigenvalue"),
    "dlam_dkd": ("1/s/(V*s/m)", "c", "d lambda / dKd of the crossing eigenvalue"),
    "lambda_real": ("1/s", "f", "first-order estimate of the real eigenvalue near 0"),
    "criticality": ("1", "i", "-1 super-critical, +1 sub-critical, 0 undetermined"),
    "n_other_unstable": ("1", "i", "eigenvalues in Re s > 0 besides the crossing pair "
                         "(-1: not certified)"),
}
#: root attributes every Hopf file has (besides the provenance)
ROOT_ATTRIBUTES = ("query", "c_cr", "R", "kp_min", "guideway_model", "fixed", "overrides",
                   "v_ratio_range", "config", "hlstab_version", "created")
#: the description of the several-magnet dataset ``gap_shape``
GAP_SHAPE = ("gap null vector of each point (the gap of magnet j oscillates as 2 Re(w "
             "gap_shape_j e^{i omega t}); largest component 1)")
#: units of the numeric root attributes
ATTRIBUTE_UNITS = {"c_cr": "m/s", "R": "ohm", "kp_min": "V/m"}
#: datasets whose values must be finite (the points' coordinates)
FINITE = ("v_ratio", "v", "kp", "kd", "omega")


def write_hopf_file(result: HopfResult, path: Path) -> Path:
    """Write ``result`` to ``path`` atomically (lock, temporary file and rename)."""
    import h5py

    from .files import hdf5_image, write_safely
    from .io import DatasetMeta, write_dataset

    if not result.provenance:
        raise ValueError("provenance: this result has no provenance (compute it with "
                         "hlstab.hopf_points)")
    p = result.points
    arrays = {"v_ratio": result.v_ratio, "v": p.v, "kp": p.kp, "kd": p.kd, "omega": p.omega,
              "c1": p.c1, "ell": p.ell, "dlam_dkp": p.dlam_dkp, "dlam_dkd": p.dlam_dkd,
              "lambda_real": p.lambda_real, "criticality": p.criticality.astype(np.int8),
              "n_other_unstable": result.others.astype(np.int8)}

    def fill(target: Any) -> None:
        with h5py.File(target, "w") as f:
            for key, value in result.provenance.items():
                f.attrs[key] = value
            f.attrs["kind"] = "hopf"
            f.attrs["query"] = result.query
            f.attrs["c_cr"] = float(result.c_cr)
            f.attrs["R"] = float(result.R)
            f.attrs["kp_min"] = float(result.kp_min)
            f.attrs["guideway_model"] = result.guideway_model
            f.attrs["fixed"] = json.dumps({k: float(v) for k, v in result.fixed.items()})
            f.attrs["overrides"] = json.dumps(result.overrides)
            f.attrs["v_ratio_range"] = json.dumps(list(result.speed_range) if result.speed_range
                                                  else None)
            f.attrs["attribute_units"] = json.dumps(ATTRIBUTE_UNITS)
            for name, (units, _, desc) in DATASETS.items():
                write_dataset(f, name, np.asarray(arrays[name]), DatasetMeta(units, ("point",), desc))
            if result.n_magnets > 1:
                f.attrs["magnets"] = json.dumps(list(result.magnets))
                f.attrs["body"] = result.body
                write_dataset(f, "gap_shape", np.asarray(result.gap_shape, dtype=np.complex128),
                              DatasetMeta("1", ("point", "magnet"), GAP_SHAPE))

    return write_safely(path, hdf5_image(fill))


def _fail(path: Path, problem: str) -> UserError:
    return UserError(f"{path}: {problem}")


def _json_attr(path: Path, attrs: dict[str, Any], name: str) -> Any:
    try:
        return json.loads(str(attrs[name]))
    except (TypeError, ValueError):
        raise _fail(path, f"attribute {name!r} is not JSON") from None


def _number_attr(path: Path, attrs: dict[str, Any], name: str) -> float:
    try:
        value = float(attrs[name])
    except (TypeError, ValueError):
        raise _fail(path, f"attribute {name!r} is not a number") from None
    if not math.isfinite(value):
        raise _fail(path, f"attribute {name!r} is not finite ({value})")
    return value


def _read_datasets(path: Path, f: Any) -> dict[str, np.ndarray]:
    import h5py

    from .hdf5 import read_array

    extra = sorted(set(f.keys()) - set(DATASETS) - {"gap_shape"})
    if extra:
        raise _fail(path, f"unexpected /{extra[0]} in a Hopf file")
    arrays: dict[str, np.ndarray] = {}
    for name, (units, dtype_kind, _) in DATASETS.items():
        if name in f and not isinstance(f[name], h5py.Dataset):
            raise _fail(path, f"/{name} is not a dataset")
        a = read_array(f, name, ["point"], path)
        kinds = {"f": "f", "c": "cf", "i": "iu"}[dtype_kind]
        if a.dtype.kind not in kinds:
            raise _fail(path, f"/{name} has dtype {a.dtype}, expected "
                              f"{ {'f': 'float', 'c': 'complex', 'i': 'integer'}[dtype_kind]}")
        stored = f[name].attrs.get("units")
        stored = stored.decode() if isinstance(stored, bytes) else stored
        if stored != units:
            raise _fail(path, f"/{name} has units {stored!r}, expected {units!r}")
        arrays[name] = a
    n = arrays["kp"].size
    for name, a in arrays.items():
        if a.size != n:
            raise _fail(path, f"/{name} has {a.size} points, /kp has {n}")
    for name in FINITE:
        if not np.all(np.isfinite(arrays[name])):
            raise _fail(path, f"/{name} has values that are not finite")
    if not np.isin(arrays["criticality"], (-1, 0, 1)).all():
        raise _fail(path, "/criticality has codes outside -1, 0, 1")
    if (arrays["n_other_unstable"] < -1).any() or (arrays["n_other_unstable"] > 127).any():
        raise _fail(path, "/n_other_unstable has counts outside -1..127")
    if (arrays["omega"] <= 0).any():
        raise _fail(path, "/omega has values <= 0 (a Hopf point has omega > 0)")
    return arrays


def read_hopf_file(path: Path) -> HopfResult:
    """Read and validate the Hopf file ``path`` (see the module docstring)."""
    import h5py

    from ..linear.hopf import HopfPoints
    from .hdf5 import root_attributes
    from .hopf import QUERIES, HopfResult
    from .io import read_kind

    kind = read_kind(path)
    if kind != "hopf":
        raise _fail(path, f"a {kind} file, not a Hopf file")
    with h5py.File(path, "r") as f:
        attrs = root_attributes(f, ROOT_ATTRIBUTES, path)
        arrays = _read_datasets(path, f)
    query = str(attrs["query"])
    if query not in QUERIES:
        raise _fail(path, f"attribute 'query' is {query!r}, expected one of {', '.join(QUERIES)}")
    fixed = _json_attr(path, attrs, "fixed")
    need = {"kp": ("v_ratio", "kp"), "kd": ("v_ratio", "kd"), "speed": ("kp", "kd")}[query]
    if not isinstance(fixed, dict) or sorted(fixed) != sorted(need) or not all(
            isinstance(fixed[k], int | float) and math.isfinite(fixed[k]) for k in need):
        raise _fail(path, f"attribute 'fixed' must give finite {' and '.join(need)} for a "
                          f"{query!r} query")
    span = _json_attr(path, attrs, "v_ratio_range")
    if query == "speed":
        if not (isinstance(span, list) and len(span) == 2
                and all(isinstance(x, int | float) and math.isfinite(x) for x in span)
                and 0 <= span[0] < span[1]):
            raise _fail(path, "attribute 'v_ratio_range' must be [low, high] with 0 <= low < high")
        speed_range: tuple[float, float] | None = (float(span[0]), float(span[1]))
    else:
        speed_range = None
    overrides = _json_attr(path, attrs, "overrides")
    if not isinstance(overrides, dict):
        raise _fail(path, "attribute 'overrides' must be a JSON object")
    points = HopfPoints(
        kp=arrays["kp"].astype(float), kd=arrays["kd"].astype(float),
        omega=arrays["omega"].astype(float), v=arrays["v"].astype(float),
        c1=arrays["c1"].astype(np.complex128), ell=arrays["ell"].astype(float),
        dlam_dkp=arrays["dlam_dkp"].astype(np.complex128),
        dlam_dkd=arrays["dlam_dkd"].astype(np.complex128),
        lambda_real=arrays["lambda_real"].astype(float),
        criticality=arrays["criticality"].astype(np.int8),
    )
    magnets, body, gap_shape = _magnets(path, attrs, points.kp.size)
    own = ({*ROOT_ATTRIBUTES, "attribute_units", "magnets", "body"}
           - {"config", "hlstab_version", "created"})
    provenance = {key: str(value) for key, value in attrs.items() if key not in own}
    return HopfResult(
        query=query, points=points, v_ratio=arrays["v_ratio"].astype(float),
        c_cr=_number_attr(path, attrs, "c_cr"), R=_number_attr(path, attrs, "R"),
        kp_min=_number_attr(path, attrs, "kp_min"),
        guideway_model=str(attrs["guideway_model"]),
        fixed={k: float(v) for k, v in fixed.items()}, speed_range=speed_range,
        n_other_unstable=arrays["n_other_unstable"].astype(np.int8),
        overrides={str(k): str(v) for k, v in overrides.items()}, provenance=provenance,
        source=str(path), magnets=magnets, body=body, gap_shape=gap_shape,
    )


def _magnets(path: Path, attrs: dict[str, Any],
             n: int) -> tuple[tuple[float, ...], str, np.ndarray | None]:
    """The several-magnet attributes and ``gap_shape`` (module docstring), validated."""
    import h5py

    from .hdf5 import read_array

    has = [name in attrs for name in ("magnets", "body")]
    with h5py.File(path, "r") as f:
        shape = read_array(f, "gap_shape", ["point", "magnet"], path) if "gap_shape" in f else None
    if not any(has) and shape is None:
        return (), "", None
    if not all(has) or shape is None:
        raise _fail(path, "several magnets need the attributes 'magnets', 'body' and /gap_shape")
    magnets = _json_attr(path, attrs, "magnets")
    if not (isinstance(magnets, list) and len(magnets) > 1
            and all(isinstance(x, int | float) and math.isfinite(x) for x in magnets)):
        raise _fail(path, "attribute 'magnets' must list two or more finite positions (m)")
    if shape.dtype.kind not in "cf" or shape.shape != (n, len(magnets)):
        raise _fail(path, f"/gap_shape must be complex of shape ({n}, {len(magnets)})")
    return tuple(float(x) for x in magnets), str(attrs["body"]), shape.astype(np.complex128)
