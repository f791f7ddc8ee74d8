"""numpy's transparent-hugepage advice is off during hlstab's runs, restored afterwards,
and left alone when the user set NUMPY_MADVISE_HUGEPAGE (hlstab.runs.pages)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from numpy._core.multiarray import _set_madvise_hugepage

from hlstab.runs import pages


def _current() -> bool:
    value = _set_madvise_hugepage(True)
    _set_madvise_hugepage(value)
    return bool(value)


def test_small_pages_switches_off_and_restores(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(pages.ENV_NAME, raising=False)
    for before in (True, False):
        _set_madvise_hugepage(before)
        with pages.small_pages():
            assert _current() is False
        assert _current() is before
    _set_madvise_hugepage(True)
    with pytest.raises(RuntimeError), pages.small_pages():
        raise RuntimeError("restored on errors too")
    assert _current() is True


def test_user_setting_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(pages.ENV_NAME, "1")
    _set_madvise_hugepage(True)
    with pages.small_pages():
        assert _current() is True
    assert pages.worker_env() == {pages.ENV_NAME: "1"}
    monkeypatch.delenv(pages.ENV_NAME)
    assert pages.worker_env() == {pages.ENV_NAME: "0"}


def test_workers_start_without_the_advice() -> None:
    """A loky worker of a run sees NUMPY_MADVISE_HUGEPAGE=0 unless the user set it."""
    code = (
        "import os\n"
        "from hlstab.runs.backends import Backend, execute\n"
        "def f(ctx, i, seed):\n"
        "    return {'x': __import__('numpy').array([os.environ.get('NUMPY_MADVISE_HUGEPAGE', '')"
        " == '0'])}, None\n"
        "if __name__ == '__main__':\n"
        "    out = dict(execute(f, None, [([0], None), ([1], None)], Backend('loky', 2)))\n"
        "    print(all(bool(a['x'][0]) for a in out.values()))\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != pages.ENV_NAME}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "True"
