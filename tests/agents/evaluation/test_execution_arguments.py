"""--workers beyond the machine and Ray addresses where no cluster answers: a message, exit 2, at once."""

from __future__ import annotations

import time

import pytest

from agents.evaluation import arguments, runner
from agents.evaluation.cli import build_parser, main
from agents.evaluation.validation import check_arguments


@pytest.fixture
def no_episodes(monkeypatch):
    monkeypatch.setattr(runner, "run_task", lambda task: pytest.fail(f"an episode ran: {task}"))


def test_workers_beyond_the_cores_are_capped_before_any_process_starts(tmp_path, capsys):
    parser = build_parser()
    args = parser.parse_args(["--agents", "rule-based", "hmdp-mpc", "--suite", "random", "--settings", "dense-calm-slow",
                              "--episodes", "50", "--workers", "1000", "--out", str(tmp_path)])  # fmt: skip
    cores = arguments.default_workers()
    assert check_arguments(parser, args).workers == cores
    assert (
        f"note: --workers 1000: capped at {cores}, the {cores} cores this process may use"
        in capsys.readouterr().err
    )
    args = parser.parse_args(
        ["--agents", "rule-based", "--suite", "paper", "--workers", "1000", "--out", str(tmp_path)]
    )
    assert check_arguments(parser, args).workers == 1
    assert "note: --workers 1000: capped at 1, the 1 episodes asked for" in capsys.readouterr().err


def test_a_run_with_workers_1000_starts_no_helper_for_one_episode(tmp_path, capsys, monkeypatch):
    started = []
    from agents.evaluation import cli

    real = cli.Workers
    monkeypatch.setattr(
        cli, "Workers", lambda processes, *a: started.append(processes) or real(processes, *a)
    )
    assert main(["--agents", "rule-based", "--suite", "paper", "--low-level", "ideal", "--workers", "1000",
                 "--no-plots", "--no-progress", "--out", str(tmp_path)]) == 0  # fmt: skip
    assert started == [1]
    assert "1 process" in capsys.readouterr().err


def test_a_ray_address_where_nothing_listens_fails_at_once(tmp_path, capsys, no_episodes):
    pytest.importorskip("ray")
    start = time.perf_counter()
    with pytest.raises(SystemExit) as error:
        main(
            ["--agents", "rule-based", "--backend", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path)]
        )
    assert error.value.code == 2 and time.perf_counter() - start < 10.0
    err = capsys.readouterr().err
    assert (
        "--address 127.0.0.1:1: no Ray cluster answers there (Connection refused within 5 s); start one with `ray start --head`"
        in err
    )
    assert "Traceback" not in err


def test_ray_address_auto_without_a_cluster_says_how_to_start_one(tmp_path, capsys, monkeypatch, no_episodes):
    pytest.importorskip("ray")
    from ray._private import services

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(
        services, "find_gcs_addresses", lambda: set()
    )  # no Ray of another test on this machine
    monkeypatch.setattr(services, "find_bootstrap_address", lambda temp_dir: None)
    with pytest.raises(SystemExit) as error:
        main(["--agents", "rule-based", "--backend", "ray", "--address", "auto", "--out", str(tmp_path)])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert (
        "--address auto: no Ray cluster is running on this machine; start one with `ray start --head`" in err
    )
    assert "Traceback" not in err and "ConnectionError" not in err


def test_a_malformed_ray_address_is_named(tmp_path, capsys, no_episodes):
    pytest.importorskip("ray")
    with pytest.raises(SystemExit):
        main(
            ["--agents", "rule-based", "--backend", "ray", "--address", "my-cluster", "--out", str(tmp_path)]
        )
    assert (
        "--address: expected auto, HOST:PORT or ray://HOST:PORT, got 'my-cluster'" in capsys.readouterr().err
    )
