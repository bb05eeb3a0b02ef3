"""The paper's case study (scripts/reproduce_paper.py) writes the figures and the decision timeline."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "reproduce_paper.py"
FIGURES = (
    "states_actions.png",
    "lateral.png",
    "gap.png",
    "frames_hmdp.png",
    "frames_rule.png",
    "ob_speed.png",
)


def load_script():
    spec = importlib.util.spec_from_file_location("reproduce_paper", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_reproduction_writes_figures_and_the_papers_timeline(tmp_path, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    assert load_script().main(["--out", str(tmp_path)]) == 0
    for name in FIGURES:
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    table = (tmp_path / "timeline.md").read_text()
    for row in (
        "| 0.4 | QLC | Initiate | QLC | Initiate |",
        "| 1.2 | Return | Abandon | QLC | Maintain |",
        "| 2.0 | QLC | Initiate | QLC | Maintain |",
    ):
        assert row in table


def test_unwritable_out_is_named(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as error:
        load_script().main(["--out", str(blocker / "sub")])
    assert error.value.code == 2
