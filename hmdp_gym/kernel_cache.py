"""Keep numba's on-disk kernel caches consistent with the sources.

numba checks a cached kernel against the file that defines it only, so a kernel that inlines a
function or a constant of another module survives that module's change with the old code. Every
package that caches kernels drops its stale caches when it is imported (:func:`drop_stale`;
:func:`drop_stale_caches_of` for one whose kernels call hmdp_gym's): a cache older than any of
the sources is deleted, and numba compiles afresh (once) at the next call.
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


PACKAGE = Path(__file__).resolve().parent
"""hmdp_gym's own folder."""


def drop_stale_caches_of(package: Path) -> None:
    """For a package whose compiled kernels call hmdp_gym's (:mod:`hmdp_gym.models`): delete its
    numba caches older than its own sources or hmdp_gym's.

    :param package: the calling package's folder (``Path(__file__).parent`` there)
    """
    drop_stale(package / "__pycache__", package, PACKAGE)
