"""The parts store: finished slices of a long run, on disk beside its output, trusted
only when they prove themselves.

Contract (the sweep uses it; the atlas reuses it unchanged).  For an output
``OUT`` the store is the directory ``OUT.parts/`` holding

* ``manifest.json``: a JSON object ``{"tool": "hlstab", "kind", "output",
  "digest", "format", "hlstab_version"}``; ``digest`` identifies the computation
  (config and options), ``output`` the file name the parts belong to;
* ``part-NNNNNNN.npz``: the arrays of slice ``N``, one file per slice, written as
  soon as the slice is finished, atomically (``.part-N.<pid>.tmp`` + rename);
* ``checksums.txt``: one line ``N sha256`` appended after each part's rename.

A part counts as done only when its checksum line exists and matches its bytes
and it loads; anything else (zero-byte, truncated, garbage, a part without a
checksum line) is recomputed on resume and the user is told which.  A manifest
that is not JSON, not an object, or for another computation is never trusted.

hlstab deletes only a directory that carries its own manifest for this output
(or, with a damaged manifest, holds nothing but the store's own file names);
anything else -- a foreign ``OUT.parts/``, ``OUT.parts`` being a file or a
symlink -- is refused with one line.  All of this runs under the output's lock
(`hlstab.results.files.output_lock`), so one run at a time owns a store.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..errors import UserError
from ..results.files import pid_alive

__all__ = ["DamagedPart", "PartsStore", "parts_dir"]

STORE_FORMAT = 2
MANIFEST = "manifest.json"
CHECKSUMS = "checksums.txt"
_PART = re.compile(r"^part-(\d+)\.npz$")
_TEMP = re.compile(r"^\.(?:part-\d+|manifest)\.(\d+)\.tmp$")
#: names of the first parts store (hlstab < the per-part checksums); still recognised as ours
_LEGACY = re.compile(r"^(?:slice-\d+\.npz|\.slice-\d+\.tmp\.npz|manifest\.tmp)$")


class DamagedPart(Exception):
    """A part that fails its checksum or does not load (``reason`` says which)."""

    def __init__(self, index: int, reason: str) -> None:
        super().__init__(f"part {index}: {reason}")
        self.index, self.reason = index, reason


def parts_dir(path: Path | str) -> Path:
    """The parts directory of the output ``path``: ``PATH.parts``."""
    path = Path(path)
    return path.with_name(path.name + ".parts")


def _read_manifest(directory: Path) -> tuple[dict | None, str]:
    """``(manifest, "")`` or ``(None, why it cannot be trusted)``."""
    try:
        text = (directory / MANIFEST).read_text()
    except FileNotFoundError:
        return None, "has no manifest"
    except (OSError, UnicodeDecodeError):
        return None, "its manifest cannot be read"
    try:
        data = json.loads(text)
    except ValueError:
        return None, "its manifest is not JSON"
    if not isinstance(data, dict):
        return None, "its manifest is not a JSON object"
    return data, ""


def _own_name(name: str) -> bool:
    return (name in (MANIFEST, CHECKSUMS) or bool(_PART.match(name)) or bool(_TEMP.match(name))
            or bool(_LEGACY.match(name)))


class PartsStore:
    """The parts of one run (see the module docstring for the contract)."""

    def __init__(self, output: Path, kind: str, digest: str) -> None:
        self.output = Path(output)
        self.dir = parts_dir(self.output)
        self.kind, self.digest = kind, digest
        self._sums: dict[int, str] = {}

    # ------------------------------------------------------------------ opening

    def _ours(self) -> tuple[bool, str]:
        """Whether the existing directory is a store of hlstab's for this output."""
        if self.dir.is_symlink():
            return False, "is a symbolic link"
        if not self.dir.is_dir():
            return False, "is not a directory"
        manifest, why = _read_manifest(self.dir)
        if manifest is not None:
            legacy = "tool" not in manifest and "hlstab_version" in manifest and "digest" in manifest
            if not legacy and manifest.get("tool") != "hlstab":
                return False, "has a manifest that hlstab did not write"
            if not legacy and manifest.get("output") != self.output.name:
                return False, f"belongs to another output ({manifest.get('output')!r})"
            return True, ""
        if why == "has no manifest":
            return False, why
        foreign = [p.name for p in self.dir.iterdir() if not _own_name(p.name)]
        if foreign:
            return False, f"{why} and holds files hlstab did not make ({foreign[0]!r})"
        return True, why

    def _refuse_foreign(self) -> None:
        ours, why = self._ours()
        if not ours:
            raise UserError(
                f"{self.dir}: {why}: it is not a parts directory hlstab made for {self.output.name}; "
                "nothing was changed (move it away or write to another file)")

    def open(self, resume: bool, source: str, notify: Callable[[str], None]) -> set[int]:
        """Start a fresh store, or reopen one to resume; returns the trusted finished
        indices.  Call it holding the output's lock."""
        exists = self.dir.exists() or self.dir.is_symlink()
        if resume and not exists:
            raise UserError(f"{self.dir}: no interrupted {self.kind} to resume here")
        if exists:
            self._refuse_foreign()
        if resume:
            manifest, why = _read_manifest(self.dir)
            if manifest is None:
                notify(f"{self.dir}: {why}: its parts cannot be trusted; computing every "
                       "slice again")
            elif manifest.get("digest") != self.digest or manifest.get("format") != STORE_FORMAT:
                if manifest.get("format", 1) != STORE_FORMAT and manifest.get("tool") != "hlstab":
                    raise UserError(f"{source}: the interrupted {self.kind} in {self.dir} was "
                                    "written by an older hlstab; start it again without resuming")
                raise UserError(
                    f"{source}: --resume: the interrupted {self.kind} in {self.dir} was started with "
                    "a different config (or --verdicts-only setting); nothing was changed")
            else:
                self._remove_stale_temporaries()
                return self._verify(notify)
        if exists:
            finished = sum(1 for q in self.dir.iterdir() if _PART.match(q.name))
            if finished and not resume:  # (a resume that cannot trust them said so above)
                notify(f"{self.dir}: discarding the {finished} finished part"
                       f"{'s' if finished > 1 else ''} of an interrupted {self.kind} "
                       "(pass --resume to continue it instead)")
            shutil.rmtree(self.dir)
        self.dir.mkdir()
        self._write_manifest()
        return set()

    def _write_manifest(self) -> None:
        info = {"tool": "hlstab", "kind": self.kind, "output": self.output.name,
                "digest": self.digest, "format": STORE_FORMAT, "hlstab_version": __version__}
        tmp = self.dir / f".manifest.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(info, indent=1) + "\n")
        os.replace(tmp, self.dir / MANIFEST)

    def _remove_stale_temporaries(self) -> None:
        for p in self.dir.iterdir():
            m = _TEMP.match(p.name)
            if (m and (int(m.group(1)) == os.getpid() or not pid_alive(int(m.group(1))))) or \
                    _LEGACY.match(p.name):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()

    def _read_checksums(self) -> dict[int, str]:
        sums: dict[int, str] = {}
        with contextlib.suppress(FileNotFoundError):
            for line in (self.dir / CHECKSUMS).read_text(errors="replace").splitlines():
                fields = line.split()
                if len(fields) == 2 and fields[0].isdigit() and re.fullmatch(r"[0-9a-f]{64}", fields[1]):
                    sums[int(fields[0])] = fields[1]
        return sums

    def _verify(self, notify: Callable[[str], None]) -> set[int]:
        self._sums = self._read_checksums()
        done, bad = set(), []
        for p in sorted(self.dir.iterdir()):
            m = _PART.match(p.name)
            if not m:
                continue
            i = int(m.group(1))
            try:
                self.load(i)
            except DamagedPart as exc:
                bad.append(f"{p.name} ({exc.reason})")
                self._sums.pop(i, None)
                p.unlink()
                continue
            done.add(i)
        if bad:
            shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
            notify(f"{self.dir}: {len(bad)} damaged part{'s' if len(bad) > 1 else ''} computed "
                   f"again: {shown}")
        return done

    # ------------------------------------------------------------------ parts

    def path(self, i: int) -> Path:
        return self.dir / f"part-{i:07d}.npz"

    def save(self, i: int, arrays: dict[str, NDArray]) -> None:
        """Write part ``i`` atomically, then record its checksum."""
        buf = io.BytesIO()
        np.savez(buf, **arrays)  # type: ignore[arg-type]
        data = buf.getvalue()
        digest = hashlib.sha256(data).hexdigest()
        tmp = self.dir / f".part-{i:07d}.{os.getpid()}.tmp"
        try:
            with open(tmp, "wb") as f:
                f.write(data)
            os.replace(tmp, self.path(i))
        except BaseException:  # a full disk, an interrupt: no half part left behind
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        with open(self.dir / CHECKSUMS, "a") as f:
            f.write(f"{i} {digest}\n")
        self._sums[i] = digest

    def load(self, i: int) -> dict[str, NDArray]:
        """The arrays of part ``i``, or `DamagedPart` if they cannot be trusted."""
        try:
            data = self.path(i).read_bytes()
        except OSError as exc:
            raise DamagedPart(i, f"cannot be read: {exc.strerror}") from None
        expected = self._sums.get(i)
        if expected is None:
            raise DamagedPart(i, "no checksum recorded")
        if hashlib.sha256(data).hexdigest() != expected:
            raise DamagedPart(i, "checksum mismatch" if data else "empty file")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise DamagedPart(i, f"does not load ({type(exc).__name__})") from None

    def remove(self) -> None:
        """Delete the store (after the output is complete)."""
        shutil.rmtree(self.dir, ignore_errors=True)
