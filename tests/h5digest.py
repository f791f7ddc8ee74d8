"""Content digests of hlstab result files: every dataset's bytes and every attribute,
except the provenance that changes from run to run (creation time, versions, platform,
wall time). Two files with equal digests hold bit-identical results."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import h5py
import numpy as np

VOLATILE = {"created", "platform", "wall_time", "hostname"}
# dimension-scale bookkeeping holds object addresses, which differ between equal files
ADDRESSES = {"REFERENCE_LIST", "DIMENSION_LIST"}


def _volatile(name: str) -> bool:
    return name in VOLATILE or name in ADDRESSES or name.endswith("_version")


def _attr_bytes(value: Any) -> bytes:
    if isinstance(value, bytes):
        return value
    if isinstance(value, str):
        return value.encode()
    return np.asarray(value).tobytes()


def digests(path: str | Path) -> dict[str, str]:
    """``{"/name": sha256, "/name@attr": sha256}`` over the whole file."""
    out: dict[str, str] = {}

    def attrs(name: str, obj: h5py.HLObject) -> None:
        for key in sorted(obj.attrs):
            if not _volatile(key):
                out[f"/{name}@{key}"] = hashlib.sha256(_attr_bytes(obj.attrs[key])).hexdigest()

    def visit(name: str, obj: h5py.HLObject) -> None:
        if isinstance(obj, h5py.Dataset):
            data = obj[()]
            h = hashlib.sha256(str(data.dtype).encode() + str(data.shape).encode())
            if data.dtype == object:  # variable-length strings: by value, not by address
                h.update(repr(np.asarray(data).tolist()).encode())
            else:
                h.update(np.ascontiguousarray(data).tobytes())
            out[f"/{name}"] = h.hexdigest()
            scales = [[dim[i].name for i in range(len(dim))] for dim in obj.dims]
            if any(scales):
                out[f"/{name}@dims"] = hashlib.sha256(repr(scales).encode()).hexdigest()
        attrs(name, obj)

    with h5py.File(path, "r") as f:
        attrs("", f)
        f.visititems(visit)
    return out


# ---- fingerprints: what a stored reference can be compared with on another CPU ----------
#
# Bit identity holds within one machine (resume, --jobs, backends: tests compare `digests`).
# Across machines the last bits of floating-point results depend on the CPU: numpy and the
# numba kernels pick SIMD paths and libm implementations by CPU (AVX-512 on the developers'
# Intel Xeon, AVX2 on an AMD EPYC), and sums, exp/log and complex square roots then round
# differently (eigenvalues by at most a few 1e-15 relative). So a stored reference keeps
# exact digests only for what cannot depend on rounding -- integers, booleans, strings, the
# NaN pattern, shapes, dims -- and, for every float dataset or attribute, sums over groups of
# elements and a fixed sample, compared with a stated relative tolerance.

#: float values per group sum: a dataset of n values has ceil(n / GROUP) group sums
GROUPS = 64
SAMPLE = 16


def _float_print(data: np.ndarray) -> dict[str, Any]:
    flat = np.asarray(data).reshape(-1)
    finite = np.isfinite(flat)
    parts = [flat.real, flat.imag] if np.iscomplexobj(flat) else [flat]
    out: dict[str, Any] = {
        "shape": list(np.shape(data)),
        "finite": hashlib.sha256(np.packbits(finite).tobytes()).hexdigest(),
        "sums": [], "abs": [], "sample": [],
    }
    n = flat.size
    bounds = np.linspace(0, n, min(GROUPS, max(n, 1)) + 1).astype(int)
    pick = np.unique(np.linspace(0, max(n - 1, 0), min(SAMPLE, n)).astype(int)) if n else []
    for part in parts:
        clean = np.where(finite, part, 0.0).astype(np.float64)
        out["sums"].append([float(clean[a:b].sum()) for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
        out["abs"].append([float(np.abs(clean[a:b]).sum()) for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
        out["sample"].append([float(clean[i]) for i in pick])
    return out


def _is_float(value: Any) -> bool:
    arr = np.asarray(value)
    return arr.dtype.kind in "fc"


#: words, not results: the resolved config text (it grows whenever the schema gains a key)
#: and the datasets' descriptions are left out of the fingerprints
PROSE = {"config", "description"}


def fingerprint(path: str | Path) -> dict[str, Any]:
    """``{"/name": {"sha": ...}}`` for exact content, ``{"/name": {"shape", "finite", "sums",
    "abs", "sample"}}`` for floats (datasets and attributes); volatile provenance and prose
    (`PROSE`) left out."""
    out: dict[str, Any] = {}

    def attrs(name: str, obj: h5py.HLObject) -> None:
        for key in sorted(obj.attrs):
            if _volatile(key) or key in PROSE:
                continue
            value = obj.attrs[key]
            if _is_float(value):
                out[f"/{name}@{key}"] = _float_print(np.asarray(value))
            else:
                out[f"/{name}@{key}"] = {"sha": hashlib.sha256(_attr_bytes(value)).hexdigest()}

    def visit(name: str, obj: h5py.HLObject) -> None:
        if isinstance(obj, h5py.Dataset):
            data = obj[()]
            if _is_float(data):
                out[f"/{name}"] = _float_print(data)
            else:
                h = hashlib.sha256(str(data.dtype).encode() + str(data.shape).encode())
                if data.dtype == object:
                    h.update(repr(np.asarray(data).tolist()).encode())
                else:
                    h.update(np.ascontiguousarray(data).tobytes())
                out[f"/{name}"] = {"sha": h.hexdigest()}
            scales = [[dim[i].name for i in range(len(dim))] for dim in obj.dims]
            if any(scales):
                out[f"/{name}@dims"] = {"sha": hashlib.sha256(repr(scales).encode()).hexdigest()}
        attrs(name, obj)

    with h5py.File(path, "r") as f:
        attrs("", f)
        f.visititems(visit)
    return out


def fingerprint_differences(expected: dict[str, Any], got: dict[str, Any], rtol: float) -> list[str]:
    """The reference entries missing from ``got`` or differing: exact entries by digest, float
    entries by shape, NaN pattern, and group sums, absolute sums and sample, each within
    ``rtol`` of its own largest magnitude (new entries are allowed)."""
    bad = []
    for key in sorted(expected):
        ref, new = expected[key], got.get(key)
        if new is None or ("sha" in ref) != ("sha" in new):
            bad.append(f"{key}: missing or of another kind")
        elif "sha" in ref:
            if ref["sha"] != new["sha"]:
                bad.append(f"{key}: content differs")
        elif ref["shape"] != new["shape"] or ref["finite"] != new["finite"]:
            bad.append(f"{key}: shape or NaN pattern differs")
        else:
            for field in ("sums", "abs", "sample"):
                a, b = np.asarray(ref[field], dtype=float), np.asarray(new[field], dtype=float)
                scale = max(float(np.max(np.abs(a), initial=0.0)), 1e-300)
                if a.shape != b.shape or not np.all(np.abs(a - b) <= rtol * scale):
                    worst = float(np.max(np.abs(a - b))) / scale if a.shape == b.shape else np.inf
                    bad.append(f"{key}: {field} differ by {worst:.2e} of its scale (tolerance {rtol:g})")
                    break
    return bad
