"""Agents from outside the package: the manual page's example benchmarked by module:Class and by
entry point, beside a shipped agent, and each way a named class can be wrong, before any episode."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from agents import AgentClassError, agent_names, make_agent
from agents.evaluation import runner
from agents.evaluation.cli import main

REPO = Path(__file__).resolve().parents[3]
PAGE = REPO / "docs" / "benchmark-your-own-agent.md"
TARGET = "my_agents.gap_keeper:GapKeeper"


def _blocks(language: str) -> list[str]:
    """The page's fenced code blocks in ``language`` ("" for plain ones)."""
    blocks, current, kind = [], None, None
    for line in PAGE.read_text().splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, kind = [], line[3:].strip()
            else:
                if kind == language:
                    blocks.append("".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def _package(root: Path, entry_point: bool = False) -> Path:
    """The page's example as a package in ``root``: its module (the block that names its file on
    its first line), an empty ``__init__.py``, and with ``entry_point`` the page's dist-info."""
    module = next(block for block in _blocks("python") if block.startswith("# my_agents/gap_keeper.py"))
    (root / "my_agents").mkdir(parents=True, exist_ok=True)
    (root / "my_agents" / "__init__.py").write_text("")
    (root / "my_agents" / "gap_keeper.py").write_text(module)
    (root / "my_agents" / "bad.py").write_text(
        "from agents import Agent\n\nclass NoEnv(Agent):\n    def __init__(self, gap=20.0):\n        pass\n\n"
        "    def act(self, obs, info=None):\n        return 0\n\nclass NoAct(Agent):\n    pass\n"
    )
    if entry_point:
        text = next(
            block for block in _blocks("") if block.startswith("# my_agents-0.1.dist-info/entry_points.txt")
        )
        dist = root / "my_agents-0.1.dist-info"
        dist.mkdir(exist_ok=True)
        (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-agents\nVersion: 0.1\n")
        (dist / "entry_points.txt").write_text(text.split("\n", 1)[1])
    return root


def _benchmark(root: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "agents.evaluation.cli", *args, "--no-progress", "--no-plots"]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=280, cwd=root)


def _rows(out: Path) -> dict[str, dict]:
    with open(out / "summary.csv") as handle:
        return {row["agent"]: row for row in csv.DictReader(handle)}


RUN = ["--suite", "random", "--settings", "sparse-calm-stopped", "--episodes", "2", "--low-level", "ideal"]


@pytest.mark.slow
def test_the_pages_example_runs_by_module_and_class_beside_a_shipped_agent(tmp_path):
    root = _package(tmp_path / "src")
    out = tmp_path / "out"
    kwargs = f"{TARGET}=" + json.dumps({"gap": 25})
    done = _benchmark(
        root,
        "--agents",
        TARGET,
        "rule-based",
        "--agent-kwargs",
        kwargs,
        *RUN,
        "--workers",
        "2",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    rows = _rows(out)
    assert (
        set(rows) == {TARGET, "rule-based"}
        and rows[TARGET]["episodes"] == rows["rule-based"]["episodes"] == "2"
    )
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    mine = [r for r in records if r["agent"] == TARGET]
    assert len(mine) == 2 and all(step_count > 0 for step_count in (r["decisions"] for r in mine))
    # both ran the same seeded episodes, and the report shows both in one table
    assert sorted(r["seed"] for r in mine) == sorted(r["seed"] for r in records if r["agent"] == "rule-based")
    summary = re.search(
        r'<table id="summary">.*?</table>', (out / "report.html").read_text(), flags=re.S
    ).group(0)
    assert f"<td>{TARGET}</td>" in summary and "<td>rule-based</td>" in summary
    run = json.loads((out / "run.json").read_text())
    assert run["arguments"]["agent_kwargs"] == [kwargs]  # a --resume must keep them


@pytest.mark.slow
def test_the_pages_example_runs_on_ray(tmp_path):
    pytest.importorskip("ray")
    root = _package(tmp_path / "src")
    out = tmp_path / "out"
    done = _benchmark(root, "--agents", TARGET, *RUN, "--backend", "ray", "--workers", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert _rows(out)[TARGET]["episodes"] == "2"


@pytest.mark.slow
def test_the_pages_example_runs_by_its_entry_point_name(tmp_path):
    root = _package(tmp_path / "src", entry_point=True)
    listed = _benchmark(root, "--list")
    assert re.search(
        r"^  gap-keeper +from the installed package my-agents \(my_agents\.gap_keeper:GapKeeper\)$",
        listed.stdout,
        re.M,
    )
    out = tmp_path / "out"
    done = _benchmark(root, "--agents", "gap-keeper", "hmdp-mpc", *RUN, "--workers", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert set(_rows(out)) == {"gap-keeper", "hmdp-mpc"}
    assert "<td>gap-keeper</td>" in (out / "report.html").read_text()


def test_make_agent_knows_an_entry_point_name(tmp_path, monkeypatch, env):
    monkeypatch.syspath_prepend(str(_package(tmp_path, entry_point=True)))
    assert "gap-keeper" in agent_names()
    agent = make_agent("gap-keeper", env, gap=25)
    assert type(agent).__name__ == "GapKeeper" and agent.gap == 25.0
    obs, info = env.reset(seed=1)
    assert info["action_mask"][agent.act(obs, info)]


@pytest.mark.parametrize(
    "agent, message",
    [
        (
            "my_agents.nope:GapKeeper",
            "agent 'my_agents.nope:GapKeeper': no module named 'my_agents.nope' (is its folder on PYTHONPATH",
        ),
        (
            "my_agents.gap_keeper:GapKeepr",
            "module my_agents.gap_keeper has no 'GapKeepr'; its agent classes: GapKeeper",
        ),
        ("my_agents.gap_keeper:np", "my_agents.gap_keeper.np is not an agents.Agent (it is a module)"),
        ("my_agents.gap_keeper:VEHICLE_LENGTH", "is not an agents.Agent (it is a float)"),
        (
            "my_agents.bad:NoEnv",
            "its constructor must take the env as its first argument, like Agent.__init__(self, env); NoEnv.__init__ takes gap=20.0",
        ),
        ("my_agents.bad:NoAct", "my_agents.bad.NoAct does not implement act"),
        ("my_agents.gap_keeper", "--agents: unknown agent 'my_agents.gap_keeper'; expected any of"),
    ],
)
def test_a_bad_outside_agent_is_named_before_any_episode(agent, message, tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(_package(tmp_path / "src")))
    monkeypatch.setattr(runner, "run_task", lambda task: pytest.fail(f"an episode ran: {task}"))
    with pytest.raises(SystemExit) as error:
        main(["--agents", agent, "--suite", "paper", "--out", str(tmp_path / "out"), "--no-progress"])
    assert error.value.code == 2
    assert message in capsys.readouterr().err
    if ":" in agent:
        with pytest.raises(AgentClassError, match=re.escape(message)):
            make_agent(agent, None)


def test_bad_agent_kwargs_are_named_before_any_episode(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(_package(tmp_path / "src")))
    monkeypatch.setattr(runner, "run_task", lambda task: pytest.fail(f"an episode ran: {task}"))
    cases = [
        (
            [TARGET],
            f"{TARGET}=" + '{"gapp": 1}',
            f"--agent-kwargs: {TARGET}: gapp: unknown keyword argument; agent '{TARGET}' accepts gap, brake_within",
        ),
        (
            ["hmdp-mpc"],
            'hmdp-mpc={"horizon": 9}',
            "--agent-kwargs: hmdp-mpc: horizon: expected an integer in 1..6, got 9",
        ),
        (
            ["hmdp-mpc"],
            "hmdp-mpc=[3]",
            "--agent-kwargs: hmdp-mpc: expected a JSON object of keyword arguments",
        ),
        (["hmdp-mpc"], "hmdp-mpc={horizon: 3}", "--agent-kwargs: hmdp-mpc: not valid JSON"),
        (
            ["hmdp-mpc"],
            'rule-based={"d_safe": 10}',
            "--agent-kwargs: 'rule-based' is not among the run's agents ['hmdp-mpc']",
        ),
    ]
    for agents, item, message in cases:
        with pytest.raises(SystemExit) as error:
            main(
                [
                    "--agents",
                    *agents,
                    "--agent-kwargs",
                    item,
                    "--suite",
                    "paper",
                    "--out",
                    str(tmp_path / "out"),
                    "--no-progress",
                ]
            )
        assert error.value.code == 2
        assert message in capsys.readouterr().err, item
