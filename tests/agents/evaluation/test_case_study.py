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


def test_the_lateral_figure_draws_every_lane_and_the_vehicles_that_change_lanes(tmp_path, monkeypatch):
    """Four lanes, the ego from lane 2 to lane 1 (to the right), M from lane 3 into lane 2: the
    figure has the three lines between lanes, the target lane's centre, and M's lateral path."""
    import gymnasium as gym

    import hmdp_gym
    from agents.evaluation import case_study
    from hmdp_gym.hmdp import Mode

    scenario = {
        "lanes_count": 4,
        "ego": {"lane": 2, "target_lane": 1, "x": 0.0, "speed": 20.0},
        "vehicles": [
            {"name": "M", "lane": 3, "x": 30.0, "speed": 20.0, "behavior": "profile",
             "lane_changes": [[0.2, 2, 2.0]]},
            {"name": "S", "lane": 0, "x": 10.0, "speed": 20.0, "behavior": "profile"},
        ],
        "duration": 10.0,
    }  # fmt: skip
    env = gym.make(
        hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal", "record_low_level": True}
    )
    env.reset(seed=0)
    trace = [record for _ in range(8) for record in env.step(int(Mode.QLC))[4]["low_level"]]
    width = env.unwrapped.config["lane_width"]
    env.close()
    paths = case_study.lateral_paths(trace)
    assert list(paths) == ["M"]  # S keeps its lane
    t, y = paths["M"]
    assert len(t) == len(trace) and y[0] == pytest.approx(3 * width) and y[-1] == pytest.approx(2 * width)
    run = {"trace": trace, "road": {"lanes": 4, "origin": 2, "target": 1}}
    figures = []
    monkeypatch.setattr(case_study.plt, "close", figures.append)
    case_study.plot_lateral(dict.fromkeys(case_study.AGENTS, run), tmp_path / "lateral.png", width)
    assert (tmp_path / "lateral.png").stat().st_size > 5000
    (ax,) = figures[0].axes
    levels = sorted(line.get_ydata()[0] for line in ax.lines if len(set(line.get_ydata())) == 1)
    assert levels == pytest.approx([0.5 * width, width, 1.5 * width, 2.5 * width])  # lines, target centre
    ego = [line for line in ax.lines if line.get_label() == "HMDP-MPC"][0]
    assert ego.get_ydata()[0] == pytest.approx(2 * width) and ego.get_ydata()[-1] < 1.5 * width
    assert sum("M changing lanes" in line.get_label() for line in ax.lines) == 2  # under both methods
