"""What the CommonRoad importer leaves out of a file, and why: a note per obstacle or situation.

Each note is one line, ``<file>: <situation or obstacle>: <why>``. :func:`from_commonroad
<hmdp_gym.scenarios.commonroad.from_commonroad>` appends them to the ``report`` list its caller
passes or, without one, warns with :class:`ImportNote` (a ``UserWarning``).
"""

from __future__ import annotations

import warnings
from pathlib import Path


class ImportNote(UserWarning):
    """Something of a CommonRoad file that the importer could not map and left out."""


class Notes:
    """The notes of one file: into ``report`` if given, else as :class:`ImportNote` warnings."""

    def __init__(self, path: Path, report: list[str] | None) -> None:
        self.path = path
        self.report = report
        self.made: list[str] = []  # every note of the file, in order

    def add(self, who: str, why: str) -> None:
        """Note that ``who`` (``"vehicle 12"``, ``"situation <name>"``, ...) was left out, and why."""
        text = f"{self.path}: {who}: {why}"
        self.made.append(text)
        if self.report is not None:
            self.report.append(text)
        else:
            warnings.warn(text, ImportNote, stacklevel=4)


def summary(notes: list[str], path: Path) -> list[str]:
    """``path``'s notes grouped by why, the whos of each why named together, in first-seen order:
    ``vehicles 298, 302: a set-based prediction (...): left out``."""
    groups: dict[str, list[str]] = {}
    for note in notes:
        who, _, why = note.removeprefix(f"{path}: ").partition(": ")
        groups.setdefault(why, []).append(who)
    lines = []
    for why, whos in groups.items():
        kinds = {who.rpartition(" ")[0] for who in whos}
        if len(whos) > 1 and len(kinds) == 1:
            kind = kinds.pop()
            whos = [f"{kind}s " + ", ".join(who.rpartition(" ")[2] for who in whos)]
        lines.append(f"{'; '.join(whos)}: {why}")
    return lines
