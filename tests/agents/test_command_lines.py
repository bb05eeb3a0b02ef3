"""What hmdp-benchmark and hmdp-train share: --list, --version, one syntax for lists and flags."""

from __future__ import annotations

import argparse

import pytest

import hmdp_gym
from agents import MODEL_AGENTS, REGISTRY
from agents.evaluation import cli as benchmark
from agents.training import cli as training
from hmdp_gym import scenarios

CLIS = {"hmdp-benchmark": benchmark, "hmdp-train": training}


@pytest.mark.parametrize("prog", CLIS)
def test_version(prog, capsys):
    with pytest.raises(SystemExit) as error:
        CLIS[prog].main(["--version"])
    assert error.value.code == 0 and capsys.readouterr().out == f"{prog} {hmdp_gym.__version__}\n"


@pytest.mark.parametrize("prog", CLIS)
def test_list_describes_every_agent_and_setting_in_a_line(prog, capsys):
    assert CLIS[prog].main(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    agents = REGISTRY if prog == "hmdp-benchmark" else MODEL_AGENTS
    described = {line.split()[0]: line for line in lines if line.startswith("  ")}
    for name in agents:
        assert REGISTRY[name].description in described[name]
    for name in scenarios.traffic_settings():
        assert scenarios.describe_setting(name) in described[name]
    for name in scenarios.adversarial_kinds():
        assert scenarios.describe_kind(name) in described[name]
    for suite in ("paper", "random", "nominal", "adversarial"):
        assert suite in described


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {option: action for action in parser._actions for option in action.option_strings}


def test_lists_of_names_and_the_progress_flag_are_spelled_alike():
    bench, train = (_options(module.build_parser()) for module in CLIS.values())
    for option in ("--agents", "--suite", "--settings"):
        assert bench[option].nargs == "+"
    assert train["--traffic-settings"].nargs == "+"
    assert "--no-progress" in bench and "--no-progress" in train
    assert not [option for option in (*bench, *train) if option.startswith("--no-progress-")]


def test_settings_help_names_the_settings():
    text = benchmark.build_parser().format_help()
    for word in (
        "sparse|medium|dense",
        "calm|moderate|sudden",
        "stopped|slow",
        *scenarios.adversarial_kinds(),
    ):
        assert word in " ".join(text.split()), word
