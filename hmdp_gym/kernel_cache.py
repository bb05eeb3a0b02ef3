"""Keep numba's on-disk kernel caches consistent with the sources.

numba checks a cached kernel against the file that defines it only, so a kernel that inlines a
function or a constant of another module survives that module's change with the old code. Every
package that caches kernels calls :func:`drop_stale` when it is imported: a cache older than any
of the given sources is deleted, and numba compiles afresh (once) at the next call.
"""

from __future__ import annotations

from pathlib import Path


def drop_stale(caches: Path, *sources: Path) -> None:
    """Delete the numba cache files (``*.nbi``, ``*.nbc``) under ``caches`` that are older than
    the newest ``*.py`` file under any of ``sources`` (directories, searched recursively)."""
    try:
        newest = max(path.stat().st_mtime for folder in sources for path in folder.rglob("*.py"))
        for cache in caches.rglob("*.nb[ic]"):
            if cache.stat().st_mtime < newest:
                cache.unlink(missing_ok=True)
    except (OSError, ValueError):  # read-only install, no sources: nothing to keep consistent
        return
