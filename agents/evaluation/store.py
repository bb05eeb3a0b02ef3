"""``episodes.jsonl``: one JSON line per finished episode, appended and flushed as it finishes.

Each line is an episode's record: its key (agent, suite, setting, index), seed, every metric of
:mod:`hmdp_gym.metrics` and the decision timeline; wall-clock numbers (decision times, episode
wall time) live apart under ``"timing"``, so two runs can be compared without them. An interrupted
run loses nothing that was finished: a truncated last line is cut off on resume.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO

EPISODES_FILE = "episodes.jsonl"
RUN_FILE = "run.json"


class EpisodesFileError(ValueError):
    """``episodes.jsonl`` holds a damaged line that is not the last one."""


def read_episodes(path: Path, repair: bool = False) -> list[dict]:
    """The records of ``episodes.jsonl``, one per complete line.

    A last line without its newline or not valid JSON (a kill mid-write) is dropped and, with
    ``repair``, cut from the file so that appending continues on a clean line. A damaged line
    elsewhere raises :class:`EpisodesFileError`.
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    records: list[dict] = []
    offset = good_end = 0
    number = 0
    while offset < len(data):
        number += 1
        newline = data.find(b"\n", offset)
        if newline < 0:  # the last line lost its newline: cut off mid-write
            break
        line, following = data[offset:newline], newline + 1
        if line.strip():
            record = _parse_line(line)
            if record is None:
                if data[following:].strip():
                    raise EpisodesFileError(f"{path}: line {number} is not a valid episode record")
                break
            records.append(record)
        offset = good_end = following
    if repair and good_end < len(data):
        with open(path, "r+b") as handle:
            handle.truncate(good_end)
    return records


def _parse_line(line: bytes) -> dict | None:
    try:
        record = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return record if isinstance(record, dict) and "key" in record and "metrics" in record else None


def comparable(record: dict) -> dict:
    """A record without its wall-clock fields, for comparing runs."""
    return {key: value for key, value in record.items() if key != "timing"}


class EpisodeWriter:
    """Appends records to ``episodes.jsonl``, each flushed at once, never one key twice.

    :param handle: the file, opened for appending
    :param done: keys already in the file (updated as records are written)
    """

    def __init__(self, handle: IO[str], done: set[str]) -> None:
        self.handle = handle
        self.done = done

    def write(self, record: dict) -> bool:
        """Append ``record``; False (nothing written) if its key is already there."""
        if record["key"] in self.done:
            return False
        self.handle.write(json.dumps(record) + "\n")
        self.handle.flush()
        self.done.add(record["key"])
        return True
