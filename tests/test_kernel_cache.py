"""foamlab.kernel_cache: a kernel that calls a changed function of another file must not run stale
machine code from numba's cache (numba checks only the kernel's own file)."""

import os
import subprocess
import sys
import textwrap

import pytest

from foamlab.kernel_cache import (
    cached_kernels,
    fingerprint,
    invalidate_stale,
    stamp_path,
)

CALLER = """
from numba import njit
from .callee import f

@njit(cache=True)
def g():
    return f()
"""


def _callee(value):
    return f"from numba import njit\n\n@njit(cache=True)\ndef f():\n    return {value}\n"


def _run(tmp_path, invalidate):
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        from foamlab.kernel_cache import invalidate_stale
        if {invalidate}:
            invalidate_stale({str(tmp_path / "pkg")!r})
        from pkg.caller import g
        print(g())
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def _package(tmp_path, monkeypatch, where):
    """The package ``pkg`` (caller.py's g calls callee.py's f, which returns 1) in ``tmp_path``, its
    kernels cached in ``__pycache__`` or under ``NUMBA_CACHE_DIR``."""
    if where == "pycache":
        monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    else:
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(CALLER)
    (pkg / "callee.py").write_text(_callee(1))
    return pkg


@pytest.mark.parametrize("where", ["pycache", "NUMBA_CACHE_DIR"])
def test_an_edit_in_a_called_file_reaches_the_cached_caller(tmp_path, monkeypatch, where):
    pkg = _package(tmp_path, monkeypatch, where)
    assert _run(tmp_path, True) == 1
    assert cached_kernels(str(pkg)), "numba wrote no cache: the test would prove nothing"
    (pkg / "callee.py").write_text(_callee(22))  # another size too, whatever the clock's resolution
    assert _run(tmp_path, True) == 22


def test_unchanged_sources_keep_their_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = tmp_path / "p"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "a.py").write_text("from numba import njit\nf = njit(lambda: 1)\n")
    invalidate_stale(str(pkg))
    kept = pkg / "__pycache__" / "a.f-1.py311.nbi"
    kept.write_text("index")
    from foamlab import kernel_cache

    kernel_cache._done.clear()  # a new process
    assert invalidate_stale(str(pkg)) == 0 and kept.exists()
    (pkg / "b.py").write_text("import numba  # no kernels defined: the cache stays\n")
    kernel_cache._done.clear()
    assert invalidate_stale(str(pkg)) == 0 and kept.exists()
    (pkg / "a.py").write_text("from numba import njit\nf = njit(lambda: 22)\n")
    kernel_cache._done.clear()
    assert invalidate_stale(str(pkg)) == 1 and not kept.exists()
    with open(stamp_path(str(pkg))) as f:
        assert f.read().strip() == fingerprint(str(pkg))


def test_fingerprint_ignores_caches_and_sees_new_files(tmp_path):
    (tmp_path / "a.py").write_text("@njit\ndef f(): pass\n")
    a = fingerprint(str(tmp_path))
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "a.nbi").write_text("")
    assert fingerprint(str(tmp_path)) == a
    (tmp_path / "b.py").write_text("@njit\ndef g(): pass\n")
    assert fingerprint(str(tmp_path)) != a
    os.remove(tmp_path / "b.py")
    assert fingerprint(str(tmp_path)) == a


@pytest.mark.parametrize("where", ["pycache", "NUMBA_CACHE_DIR"])
def test_cached_says_whether_a_kernel_has_machine_code_in_the_cache(tmp_path, monkeypatch, where):
    from foamlab.kernel_cache import cached

    pkg = _package(tmp_path, monkeypatch, where)
    assert not cached(str(pkg / "caller.py"), "g")
    assert _run(tmp_path, False) == 1  # compiles g (and f) into the cache
    assert cached(str(pkg / "caller.py"), "g") and cached(str(pkg / "callee.py"), "f")
    assert not cached(str(pkg / "caller.py"), "f") and not cached(str(pkg / "caller.py"), "gg")
