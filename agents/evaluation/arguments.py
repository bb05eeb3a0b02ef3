"""Argument types and checks shared by the command-line interfaces (``hmdp-benchmark``, ``hmdp-train``)."""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path


def int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)


def check_names(parser: argparse.ArgumentParser, option: str, names: list[str]) -> list[str]:
    """A list of names given with spaces (``nargs="+"``); a comma inside one is an error that says so."""
    for name in names:
        if "," in name:
            parser.error(f"{option}: {name!r}: separate names with spaces, not commas")
    return list(dict.fromkeys(names))


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def writable_directory(parser: argparse.ArgumentParser, option: str, path: Path) -> Path:
    """Create ``path`` if needed and check a file can be written there; ``parser.error`` otherwise."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as error:
        parser.error(f"{option}: cannot write to {str(path)!r}: {error.strerror or error}")
    return path
