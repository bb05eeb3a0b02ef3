"""The manual's table of the shipped recordings (Scenarios, Real traffic), made by the importer:
per file, its situations, its recorded lane changes and what was left out, and why.

``python -m hmdp_gym.scenarios.commonroad_table`` prints it; ``--write`` puts it into
``docs/scenarios.md`` between its markers (a test checks that the manual's is this one).
"""

from __future__ import annotations

import sys
from pathlib import Path

from hmdp_gym.scenarios.commonroad import HORIZON, imported, shipped_files
from hmdp_gym.scenarios.commonroad_notes import summary
from hmdp_gym.scenarios.commonroad_situations import Recording

MARKERS = ("<!-- shipped-recordings table: python -m hmdp_gym.scenarios.commonroad_table --write -->",
           "<!-- end of the shipped-recordings table -->")  # fmt: skip
HEADER = (
    "| file | situations | vehicles' lane changes: situations / lanelet count | left out, and why |\n"
    "|---|---|---|---|"
)


def lanelet_count(recording: Recording) -> int:
    """The recorded vehicles' moves from one lane to another, sample by sample (a plain count:
    a vehicle wobbling on a lane line counts each crossing)."""
    count = 0
    for track in recording.tracks:
        held = [lane for lane in track.lanes if lane is not None]
        count += sum(1 for a, b in zip(held, held[1:], strict=False) if a != b)
    return count


def row(path: Path, recording: Recording) -> str:
    """A file's line of the table."""
    names = [s["name"].partition("/")[2] for s in recording.found]
    own = [f"`{s['name'].partition('/')[2]}`" for s in recording.found if _is_problem(recording, s)]
    vehicles = [f"`{s['name'].partition('/')[2]}`" for s in recording.found if not _is_problem(recording, s)]
    parts = [f"planning problem {', '.join(own)}"] if own else []
    if vehicles:
        parts.append(f"vehicle{'s' * (len(vehicles) > 1)} {', '.join(vehicles)}")
    found = f"{len(names)}: {'; '.join(parts)}" if names else "0: `NoLaneChangeError`"
    mapped = len(vehicles)
    left = [line.removesuffix(": left out") for line in summary(recording.notes.made, path)]
    return (
        f"| `{path.name}` | {found} | {mapped} / {lanelet_count(recording)} | "
        f"{'; '.join(left) if left else '—'} |"
    )


def table(recordings: dict[Path, Recording]) -> str:
    """The table, a line per file (each file's :func:`~hmdp_gym.scenarios.commonroad.imported`)."""
    lines = [HEADER] + [row(path, recordings[path]) for path in sorted(recordings, key=lambda p: p.name)]
    total = sum(len(r.found) for r in recordings.values())
    own = sum(1 for r in recordings.values() for s in r.found if _is_problem(r, s))
    count = sum(lanelet_count(r) for r in recordings.values())
    return "\n".join(lines) + (
        f"\n\n{len(recordings)} files, {total} situations: {own} planning problems and {total - own} "
        f"recorded vehicles' lane changes, of {count} moves between lanes that a lanelet-by-lanelet count finds."
    )


def _is_problem(recording: Recording, situation: dict) -> bool:
    return situation["name"].partition("/")[2] in {str(p) for p in recording.problems.planning_problem_dict}


def shipped_table(horizon: float = HORIZON) -> str:
    """The table of every shipped file."""
    return table({path: imported(path, [], horizon) for path in shipped_files()})


def replaced(text: str, new_table: str) -> str:
    """``text`` (the manual) with the table between :data:`MARKERS` replaced."""
    start, end = text.index(MARKERS[0]) + len(MARKERS[0]), text.index(MARKERS[1])
    return f"{text[:start]}\n{new_table}\n{text[end:]}"


def main(argv: list[str]) -> int:
    made = shipped_table()
    if "--write" in argv:
        manual = Path(__file__).resolve().parents[2] / "docs" / "scenarios.md"
        manual.write_text(replaced(manual.read_text(), made))
    else:
        print(made)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main(sys.argv[1:]))
