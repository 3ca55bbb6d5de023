"""Keep numba's on-disk kernel cache honest for foamlab's own kernels.

numba's ``cache=True`` keys a kernel's cached machine code on *its own* source file (path, size,
modification time). A kernel that calls a compiled function of another file, such as
``render/renderer.py``'s ``render_rows`` calling ``render/shading.py``'s ``walk_ray``, keeps loading
the old code after only the other file changed (numba's documented limitation: "changes in other
files are not detected"). A pip install or upgrade replaces every file at once, so it is safe;
an editable checkout where one file is edited is not, and would render or simulate with stale
kernels until the caller's file is touched too.

:func:`invalidate_stale` fixes that: it fingerprints every ``.py`` file of the package (relative
path, size, modification time; only the modules that define kernels) and, when
the fingerprint differs from the one stored beside the
cache, deletes the package's cached kernels (``*.nbi`` index and ``*.nbc`` code files) so each is
compiled afresh once. They are where numba puts them: in each source folder's ``__pycache__``, or,
where ``NUMBA_CACHE_DIR`` is set, in its ``<folder name>_<sha1 of the folder's absolute path>``
subfolders (numba's ``_CacheLocator.get_suitable_cache_subpath``, written out here so that importing
foamlab does not import numba). It is called when the compiled modules
are first imported (``foamlab.sim`` and ``foamlab.render``); its cost is one ``stat`` a file.
Where the package's folder is not writable (a system install) it does nothing: numba then keeps
its cache elsewhere and every file of an upgrade changes together.
"""

from __future__ import annotations

import hashlib
import os

STAMP = "foamlab-kernels.stamp"
_done: set[str] = set()


KERNEL_MARKS = (b"@njit", b"njit(", b"@numba.", b"@kernel")  # kernel definitions (sim/_jit.py's kernel too)


def _kernel_file(path: str) -> bool:
    """A module that defines compiled kernels (one of :data:`KERNEL_MARKS` in its text); the
    constants kernels read live in such modules too. Editing the command line, the viewer or the
    docs keeps the compiled kernels."""
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError:
        return True
    return any(m in text for m in KERNEL_MARKS)


def fingerprint(root: str) -> str:
    """A digest of (relative path, size, mtime in ns) of every kernel module under ``root``."""
    h = hashlib.sha256()
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x != "__pycache__" and not x.startswith("."))
        for f in sorted(files):
            p = os.path.join(d, f)
            if f.endswith(".py") and _kernel_file(p):
                st = os.stat(p)
                h.update(f"{os.path.relpath(p, root)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _source_dirs(root: str) -> list[str]:
    out = []
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x != "__pycache__" and not x.startswith("."))
        if any(f.endswith(".py") for f in files):
            out.append(os.path.abspath(d))
    return out


def _numba_cache_dir() -> str:
    return os.environ.get("NUMBA_CACHE_DIR", "")


def _cache_folder(d: str) -> str:
    """Where numba keeps the cached kernels of the source folder ``d`` (an absolute path)."""
    base = _numba_cache_dir()
    if base:
        return os.path.join(base, f"{os.path.basename(d)}_{hashlib.sha1(d.encode()).hexdigest()}")
    return os.path.join(d, "__pycache__")


def cache_folders(root: str) -> list[str]:
    """The folders where numba keeps the cached kernels of ``root``'s source folders."""
    return [_cache_folder(d) for d in _source_dirs(root)]


def cached_kernels(root: str) -> list[str]:
    """numba's cache files (``*.nbi``, ``*.nbc``) of ``root``'s source folders."""
    out = []
    for c in cache_folders(root):
        if os.path.isdir(c):
            out += [os.path.join(c, f) for f in sorted(os.listdir(c)) if f.endswith((".nbi", ".nbc"))]
    return out


def cached(source_file: str, qualname: str) -> bool:
    """Whether numba's cache holds machine code of the kernel ``qualname`` defined in
    ``source_file`` (its ``<module>.<qualname>-<line>.py<ver>.<k>.nbc`` files, in the folder
    :func:`cache_folders` names); False where that folder cannot be read."""
    folder = _cache_folder(os.path.dirname(os.path.abspath(source_file)))
    prefix = f"{os.path.splitext(os.path.basename(source_file))[0]}.{qualname}-"
    try:
        return any(f.startswith(prefix) and f.endswith(".nbc") for f in os.listdir(folder))
    except OSError:
        return False


def stamp_path(root: str) -> str:
    base = _numba_cache_dir()
    if base:
        return os.path.join(base, f"{STAMP}-{hashlib.sha1(os.path.abspath(root).encode()).hexdigest()[:16]}")
    return os.path.join(root, "__pycache__", STAMP)


def invalidate_stale(root: str | None = None) -> int:
    """Delete ``root``'s cached kernels (default: this package) if any of its source files changed
    since the last call that stored the stamp; returns how many cache files went. Once a process."""
    root = os.path.dirname(os.path.abspath(__file__)) if root is None else os.path.abspath(root)
    if root in _done:
        return 0
    _done.add(root)
    stamp = stamp_path(root)
    try:
        os.makedirs(os.path.dirname(stamp), exist_ok=True)
        if not os.access(os.path.dirname(stamp), os.W_OK):
            return 0
        now = fingerprint(root)
        try:
            with open(stamp, encoding="ascii") as f:
                if f.read().strip() == now:
                    return 0
        except OSError:
            pass
        gone = 0
        for p in cached_kernels(root):
            try:
                os.remove(p)
                gone += 1
            except OSError:
                pass
        tmp = f"{stamp}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="ascii") as f:
            f.write(now + "\n")
        os.replace(tmp, stamp)
        return gone
    except OSError:  # a read-only or odd file system: numba's own per-file check still applies
        return 0
