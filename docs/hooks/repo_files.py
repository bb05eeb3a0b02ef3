"""MkDocs hook: files of the repository outside ``docs/`` that the pages link or show.

The pages live in ``docs/`` and link to results, examples and the changelog as GitHub shows them,
``../results/paper/gap.png``. MkDocs knows only the files under ``docs_dir``, so such a link would
be a dead one. This hook adds each file matched by ``PATTERNS`` to the site's files under its
repository path (``results/paper/gap.png`` in the built site), with the source name the pages'
links resolve to (``../results/paper/gap.png``): the link checker of ``--strict`` then checks
them like any other, and nothing is copied into ``docs/`` or committed twice. A Markdown file
(``CHANGELOG.md``, ``results/**/*.md``) becomes a page of the site.
"""

from __future__ import annotations

import glob
import os

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.structure.files import File, Files, InclusionLevel

PATTERNS = (
    "CHANGELOG.md",
    "examples/*.json",
    "results/**/*.md",
    "results/**/*.png",
    "results/**/*.html",
    "results/**/*.csv",
    "results/**/*.json",
)


def repository_files(root: str, patterns: tuple[str, ...] = PATTERNS) -> list[str]:
    """The repository paths (``/``-separated, relative to ``root``) that ``patterns`` match."""
    found = set()
    for pattern in patterns:
        for path in glob.glob(os.path.join(root, pattern), recursive=True):
            if os.path.isfile(path):
                found.add(os.path.relpath(path, root).replace(os.sep, "/"))
    return sorted(found)


def destination(path: str, use_directory_urls: bool) -> str:
    """Where a repository file lands in the site: as it is, or rendered if it is Markdown."""
    stem, ext = os.path.splitext(path)
    if ext != ".md":
        return path
    if path == "CHANGELOG.md":
        stem = "changelog"
    return f"{stem}/index.html" if use_directory_urls else f"{stem}.html"


def on_files(files: Files, config: MkDocsConfig) -> Files:
    docs_dir = config["docs_dir"]
    root = os.path.dirname(os.path.abspath(docs_dir))
    for path in repository_files(root):
        # Set here: MkDocs would exclude a path that starts with a dot ("../"). The results' own
        # pages are reached by links, not the nav.
        inclusion = InclusionLevel.NOT_IN_NAV if path.startswith("results/") else InclusionLevel.INCLUDED
        files.append(
            File(
                posixpath_up(os.path.relpath(root, docs_dir), path),
                src_dir=docs_dir,
                dest_dir=config["site_dir"],
                use_directory_urls=config["use_directory_urls"],
                dest_uri=destination(path, config["use_directory_urls"]),
                inclusion=inclusion,
            )
        )
    return files


def posixpath_up(up: str, path: str) -> str:
    """``path`` seen from ``docs_dir``: ``../results/x.png`` for the repository's ``results/x.png``."""
    return f"{up.replace(os.sep, '/')}/{path}"
