"""The benchmark: outputs, statistics, resume after a real kill, workers and Ray give the same episodes."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.evaluation import runner
from agents.evaluation.cli import main
from agents.evaluation.report import markdown_table
from agents.evaluation.statistics import summarise, wilson_interval
from agents.evaluation.store import EpisodesFileError, comparable, read_episodes
from agents.evaluation.tasks import episode_seed, plan_tasks
from agents.evaluation.videos import worst_episodes
from hmdp_gym import scenarios
from hmdp_gym.scenarios.commonroad import DATA_DIR

REPO = Path(__file__).resolve().parents[3]
SCRIPT = REPO / "scripts" / "benchmark.py"
TIMING_COLUMNS = {"decision_time_mean_ms", "decision_time_p99_ms"}


def _records(out: Path) -> list[dict]:
    return sorted((comparable(r) for r in read_episodes(out / "episodes.jsonl")), key=lambda r: r["key"])


def _summary(out: Path) -> list[dict]:
    with open(out / "summary.csv") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING_COLUMNS} for row in csv.DictReader(handle)]


# --------------------------------------------------------------------------- statistics
def test_wilson_interval_matches_hand_computed_values():
    # p = k/n, z = 1.96: centre (p + z²/2n) / (1 + z²/n), half-width z sqrt(p(1-p)/n + z²/4n²) / (1 + z²/n).
    # 0/10: centre = half = 0.19208 / 1.38415 = 0.13877  -> (0, 0.2775)
    # 5/10: centre 0.5, half = 1.96 * sqrt(0.025 + 0.009604) / 1.38415 = 0.26339 -> (0.2366, 0.7634)
    # 1/4:  centre = (0.25 + 0.48018) / 1.96037 = 0.37247, half = 1.96 * sqrt(0.046875 + 0.060025) / 1.96037
    #       = 0.32688 -> (0.0456, 0.6994)
    for k, n, low, high in (
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (1, 4, 0.0456, 0.6994),
        (10, 10, 0.7225, 1.0),
    ):
        got = wilson_interval(k, n)
        assert got == pytest.approx((low, high), abs=5e-5), (k, n, got)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def _fake(
    agent: str, index: int, collision: bool, success: bool, ttg, ttc, times, at_fault=None, phase=None
) -> dict:
    metrics = {
        "collision": collision, "collision_at_fault": collision if at_fault is None else at_fault,
        "collision_phase": phase,
        "success": success, "time_to_goal": ttg, "aborts": 1, "min_ttc": ttc, "rss_seconds": 0.5,
        "max_jerk": 10.0, "max_lateral_acceleration": 1.0, "mean_speed": 20.0, "cost": 30.0,
        "min_gap_rear_during_change": None, "duration": 5.0, "min_gap_Or": 40.0, "min_gap_Og": 12.0, "min_gap_Ob": None,
    }  # fmt: skip
    return {"key": f"{agent}|random|s|{index}", "agent": agent, "suite": "random", "setting": "s", "index": index,
            "metrics": metrics, "timing": {"decision_time_s": times}}  # fmt: skip


def test_summary_statistics():
    records = [
        _fake("rule-based", 0, True, False, None, 0.0, [0.001, 0.002], at_fault=False, phase="after-goal"),
        _fake("rule-based", 1, False, True, 3.0, 2.0, [0.003]),
        _fake("rule-based", 2, False, True, 5.0, None, [0.004] * 97),
        _fake("rule-based", 3, True, False, None, 0.0, [0.100], at_fault=True, phase="during-change"),
    ]
    (row,) = summarise(records)
    assert (row["episodes"], row["collisions"], row["collisions_at_fault"], row["successes"]) == (4, 2, 1, 2)
    phases = (row["collisions_before_change"], row["collisions_during_change"], row["collisions_after_goal"])
    assert phases == (0, 1, 1)
    assert "| 2 (1) | 0 / 1 / 1 |" in markdown_table([row])
    assert (row["collision_rate_low"], row["collision_rate_high"]) == pytest.approx(wilson_interval(2, 4))
    assert row["time_to_goal_mean"] == 4.0  # successful episodes only
    assert row["min_ttc_worst"] == 0.0 and row["min_ttc_median"] == 1.0  # None counts as never closing (inf)
    assert row["min_gap_worst"] == 12.0 and row["aborts_total"] == 4
    times = [0.001, 0.002, 0.003] + [0.004] * 97 + [0.100]  # 101 decisions: p99 is the 100th smallest
    assert row["decision_time_mean_ms"] == pytest.approx(1e3 * sum(times) / len(times))
    assert row["decision_time_p99_ms"] == pytest.approx(4.0)


# --------------------------------------------------------------------------- seeds and plans
def test_episode_seeds_are_agent_independent_and_distinct():
    tasks = plan_tasks(
        ["rule-based", "hmdp-mpc"],
        {"random": ["dense-calm-slow", "sparse-calm-slow"], "paper": ["paper"]},
        3,
        0,
    )
    by_episode: dict[tuple, set[int]] = {}
    for task in tasks:
        by_episode.setdefault((task.suite, task.setting, task.index), set()).add(task.seed)
    assert all(len(seeds) == 1 for seeds in by_episode.values())  # every agent meets the same episodes
    assert len({next(iter(s)) for s in by_episode.values()}) == len(by_episode)
    assert len(tasks) == 2 * (2 * 3 + 1)  # the fixed paper scenario runs once per agent
    assert episode_seed(0, "random", "dense-calm-slow", 0) == episode_seed(0, "random", "dense-calm-slow", 0)
    assert episode_seed(1, "random", "dense-calm-slow", 0) != episode_seed(0, "random", "dense-calm-slow", 0)


# --------------------------------------------------------------------------- outputs
@pytest.mark.slow
def test_outputs(reference, small_run):
    lines = (reference / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == small_run.episodes
    records = [json.loads(line) for line in lines]
    assert len({r["key"] for r in records}) == small_run.episodes
    for r in records:
        assert {"agent", "suite", "setting", "seed", "index", "metrics", "timeline", "timing"} <= set(r)
        assert {"collision", "collision_at_fault", "success", "time_to_goal", "aborts", "min_ttc", "rss_seconds",
                "max_jerk", "max_lateral_acceleration", "mean_speed", "cost", "min_gap_Or", "min_gap_Og",
                "min_gap_Ob", "min_gap_rear_during_change"} <= set(r["metrics"])  # fmt: skip
        assert len(r["timeline"]) == r["decisions"] == len(r["timing"]["decision_time_s"])
        assert all({"time", "mode", "hmdp_action"} <= set(d) for d in r["timeline"])
        assert r["timeline"][-1]["time"] == pytest.approx(r["metrics"]["duration"])
    rows = _summary(reference)
    assert [(r["agent"], r["suite"]) for r in rows] == [
        ("hmdp-mpc", "random"), ("hmdp-mpc", "adversarial"), ("rule-based", "random"), ("rule-based", "adversarial"),
    ]  # fmt: skip
    for row in rows:
        members = [r for r in records if (r["agent"], r["suite"]) == (row["agent"], row["suite"])]
        assert int(row["episodes"]) == len(members) == 2
        assert int(row["collisions"]) == sum(r["metrics"]["collision"] for r in members)
        assert int(row["collisions_at_fault"]) == sum(r["metrics"]["collision_at_fault"] for r in members)
    rule_adv = next(r for r in rows if (r["agent"], r["suite"]) == ("rule-based", "adversarial"))
    assert rule_adv["collisions"] == "2"  # the rule-based agent meets the emerging vehicle
    md = (reference / "summary.md").read_text()
    meta = json.loads((reference / "run.json").read_text())
    assert "| rule-based | adversarial | 2 | 2 (" in md and "collision rate [95% CI]" in md
    assert (
        meta["version"] in md
        and meta["arguments"]
        == {
            "seed": 7,
            "low_level": "ideal",
            "after_goal": "idm",
            "model": None,
            "agent_kwargs": None,
            "crime": None,
        }
        and meta["env_config"]["low_level"] == "ideal"
    )
    (invocation,) = meta["invocations"]
    assert invocation["status"] == "finished" and invocation["episodes_run"] == small_run.episodes
    assert meta["git_commit"] is None or meta["git_commit"] in md
    for name in ("rates", "collision_rate", "success_rate", "min_ttc", "time_to_goal", "timeline"):
        assert (reference / "plots" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    videos = sorted((reference / "videos").glob("*.mp4"))
    assert [v.name.split("_")[0] for v in videos] == ["hmdp-mpc", "rule-based"]
    imageio = pytest.importorskip("imageio.v3")
    (worst,) = worst_episodes(records, "rule-based", 1)
    assert worst["metrics"]["collision"] or all(
        not r["metrics"]["collision"] for r in records if r["agent"] == "rule-based"
    )
    frames = imageio.imread(videos[1])
    assert videos[1].name == f"rule-based_{worst['suite']}_{worst['setting']}_{worst['index']}.mp4"
    assert (
        frames.ndim == 4 and len(frames) == round(worst["metrics"]["duration"] / 0.1) + 1
    )  # a frame per T_l


@pytest.mark.slow
def test_workers_do_not_change_the_episodes(reference, small_run, tmp_path):
    start = time.perf_counter()
    assert main([*small_run.args, "--workers", "2", "--no-plots", "--out", str(tmp_path)]) == 0
    print(f"\n2 workers: {time.perf_counter() - start:.1f} s")
    assert _records(tmp_path) == _records(reference)
    assert _summary(tmp_path) == _summary(reference)


def _descendants(pid: int) -> list[int]:
    """Child processes of ``pid``, their children, ... (Linux /proc). Every thread's children: the
    benchmark starts its helpers (and the fork server) from a thread of its own."""
    children = []
    for children_file in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            children += [int(c) for c in children_file.read_text().split()]
        except OSError:  # the thread ended meanwhile
            continue
    return children + [d for c in children for d in _descendants(c)]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").exists() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


@pytest.mark.slow
def test_resume_after_a_kill_gives_the_uninterrupted_result(reference, small_run, tmp_path):
    episodes = tmp_path / "episodes.jsonl"
    command = [
        sys.executable,
        str(SCRIPT),
        *small_run.args,
        "--workers",
        "2",
        "--no-plots",
        "--out",
        str(tmp_path),
    ]
    process = subprocess.Popen(
        command, cwd=REPO, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and process.poll() is None:
            # Mid-run, once a helper is up (fork server, resource tracker, helper); this process
            # plays episodes too and may get far while its helpers start: then two before the end.
            written = episodes.read_bytes().count(b"\n") if episodes.exists() else 0
            if written >= 1 and (len(_descendants(process.pid)) >= 3 or written >= small_run.episodes - 2):
                break
            time.sleep(0.01)
        assert process.poll() is None, process.stderr.read().decode()
        workers = _descendants(process.pid)  # worker processes, fork server, resource tracker
        process.send_signal(signal.SIGKILL)  # a real signal to the real process, mid-run
        process.wait(timeout=10)
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "worker processes outlived the killed benchmark"
    finally:
        if any(_alive(w) for w in workers) or process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        process.stderr.close()
    assert process.returncode == -signal.SIGKILL and len(workers) >= 2  # at least the fork server's
    written = episodes.read_bytes().count(b"\n")
    assert 1 <= written < small_run.episodes  # killed midway
    with open(episodes, "ab") as handle:  # as if the kill had landed mid-write
        handle.write(b'{"key": "hmdp-mpc|adversarial|emerging-rear|1", "agent": "hmdp-m')
    with pytest.raises(SystemExit) as error:  # a rerun must say whether it continues or restarts
        main([*small_run.args, "--workers", "1", "--no-plots", "--out", str(tmp_path)])
    assert error.value.code == 2
    assert main([*small_run.args, "--workers", "1", "--no-plots", "--resume", "--out", str(tmp_path)]) == 0
    lines = episodes.read_text().splitlines()
    assert (
        len(lines) == small_run.episodes
        and len({json.loads(line)["key"] for line in lines}) == small_run.episodes
    )
    assert _records(tmp_path) == _records(reference)  # episode for episode, wall-clock fields aside
    assert _summary(tmp_path) == _summary(reference)
    assert (
        main([*small_run.args, "--no-plots", "--resume", "--out", str(tmp_path)]) == 0
    )  # nothing left: nothing added
    assert len(episodes.read_text().splitlines()) == small_run.episodes


@pytest.mark.slow
def test_resume_adds_agents_and_episodes_and_the_summary_covers_the_whole_file(tmp_path, capsys):
    common = ["--settings", "dense-calm-slow", "--low-level", "ideal", "--workers", "1", "--no-plots"]
    common += ["--no-progress", "--out", str(tmp_path)]
    assert main(["--agents", "rule-based", "--episodes", "2", *common]) == 0
    assert main(["--agents", "hmdp-mpc", "--episodes", "1", "--resume", *common]) == 0  # another agent
    assert main(["--agents", "rule-based", "--episodes", "3", "--resume", *common]) == 0  # one more episode
    rows = {row["agent"]: int(row["episodes"]) for row in _summary(tmp_path)}
    assert rows == {"hmdp-mpc": 1, "rule-based": 3}  # every episode in the file, not the last command's
    run = json.loads((tmp_path / "run.json").read_text())
    assert [(i["agents"], i["episodes_run"], i["status"]) for i in run["invocations"]] == [
        (["rule-based"], 2, "finished"), (["hmdp-mpc"], 1, "finished"), (["rule-based"], 1, "finished"),
    ]  # fmt: skip
    summary = (tmp_path / "summary.md").read_text()
    assert all(i["command"] in summary for i in run["invocations"])
    capsys.readouterr()
    with pytest.raises(SystemExit) as error:  # a resume-invariant argument is refused, as before
        main(["--agents", "rule-based", "--seed", "1", "--resume", *common])
    assert error.value.code == 2
    assert f"--resume: the run in {str(tmp_path)!r} used --seed 0, not 1" in capsys.readouterr().err


@pytest.mark.slow
def test_ray_backend_gives_the_same_episodes(reference, small_run, tmp_path):
    pytest.importorskip("ray")
    assert (
        main([*small_run.args, "--backend", "ray", "--workers", "2", "--no-plots", "--out", str(tmp_path)])
        == 0
    )
    assert _records(tmp_path) == _records(reference)


def test_read_episodes_tolerates_only_a_truncated_last_line(tmp_path):
    path = tmp_path / "episodes.jsonl"
    good = [json.dumps({"key": f"a|random|s|{i}", "metrics": {}}) for i in range(2)]
    path.write_text("\n".join(good) + '\n{"key": "a|ran')
    assert [r["key"] for r in read_episodes(path, repair=True)] == ["a|random|s|0", "a|random|s|1"]
    assert path.read_text() == "\n".join(good) + "\n"  # cut back to the last complete line
    path.write_text(good[0] + "\n{broken\n" + good[1] + "\n")
    with pytest.raises(EpisodesFileError, match="line 2"):
        read_episodes(path)


# --------------------------------------------------------------------------- bad arguments
@pytest.fixture
def no_episodes(monkeypatch):
    def fail(task):  # pragma: no cover - reached only on a bug
        raise AssertionError(f"an episode ran: {task}")

    monkeypatch.setattr(runner, "run_task", fail)


def _bad_file(tmp_path: Path) -> str:
    data = scenarios.paper_scenario()
    data["vehicles"][1]["lane"] = "middle"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize(
    "args, named",
    [
        (["--agents", "rule-based", "alphago"], "--agents: unknown agent 'alphago'"),
        (["--suite", "highway"], "--suite: unknown suite 'highway'"),
        (["--settings", "dense-calm-fast"], "--settings: unknown setting 'dense-calm-fast'"),
        (["--suite", "paper", "--settings", "dense-calm-slow"], "--settings"),
        (["--episodes", "0"], "argument --episodes: must be >= 1"),
        (["--workers", "0"], "argument --workers: must be >= 1"),
        (["--low-level", "pid"], "argument --low-level"),
        (["--out", "{file}/sub"], "--out: cannot write"),
        (["--suite", "{bad}"], "scenario.vehicles[1].lane"),
        (["--suite", "{missing}"], "--suite:"),
        (["--address", "auto"], "--address"),
        (["--model", "dqn={missing}"], "--model: dqn: model file"),
        (["--model", "alphago=x.zip"], "--model: expected NAME=PATH"),
        (
            ["--agents", "rule-based,hmdp-mpc"],
            "--agents: 'rule-based,hmdp-mpc': separate names with spaces, not commas",
        ),
        (
            ["--settings", "dense-calm-slow,dense-calm-stopped"],
            "--settings: 'dense-calm-slow,dense-calm-stopped': separate",
        ),
        (
            ["--timeline-episode", "random/dense-calm-slow/7"],
            "--timeline-episode: no episode 'random/dense-calm-slow/7'",
        ),
        (["--timeline-episode", "dense-calm-slow"], "--timeline-episode: expected SUITE/SETTING/INDEX"),
        (["--suite", "{no_lane_change}"], "USA_US101-5_1_T-1.xml: no lane change in it"),
        (["--suite", "{not_commonroad}"], "not a CommonRoad scenario file"),
    ],
)
def test_bad_arguments_fail_at_once(args, named, tmp_path, capsys, no_episodes):
    blocker = tmp_path / "file.txt"
    blocker.write_text("")
    (tmp_path / "road.xml").write_text("<road/>")
    subs = {"{file}": str(blocker), "{bad}": _bad_file(tmp_path), "{missing}": str(tmp_path / "nope.json"),
            "{no_lane_change}": str(DATA_DIR / "USA_US101-5_1_T-1.xml"), "{not_commonroad}": str(tmp_path / "road.xml")}  # fmt: skip
    args = [next((a.replace(k, v) for k, v in subs.items() if k in a), a) for a in args]
    out = tmp_path / "out"
    start = time.perf_counter()
    with pytest.raises(SystemExit) as error:
        main(["--agents", "rule-based", "--out", str(out), "--no-progress", *args])
    assert error.value.code == 2
    assert named in capsys.readouterr().err
    assert not (out / "episodes.jsonl").exists()
    assert time.perf_counter() - start < 10.0


def test_resume_refuses_a_changed_after_goal(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--agents", "rule-based", "--suite", "paper", "--after-goal", "terminate", "--low-level", "ideal",
                 "--workers", "1", "--no-plots", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    with pytest.raises(SystemExit) as error:
        main(
            [
                "--agents",
                "rule-based",
                "--suite",
                "paper",
                "--low-level",
                "ideal",
                "--resume",
                "--out",
                str(out),
            ]
        )
    assert error.value.code == 2
    assert "used --after-goal 'terminate', not 'idm'" in capsys.readouterr().err


def test_explicit_agent_without_a_model_fails_at_once(tmp_path, capsys, no_episodes):
    """A named RL agent whose model file is missing stops the run before any episode."""
    pytest.importorskip("stable_baselines3")
    missing = tmp_path / "missing.zip"
    with pytest.raises(SystemExit) as error:
        main(
            ["--agents", "dqn", "--model", f"dqn={missing}", "--out", str(tmp_path / "out"), "--no-progress"]
        )
    assert error.value.code == 2
    assert f"--model: dqn: model file '{missing}' does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_a_failing_episode_stops_the_run_with_its_key_and_keeps_the_others(tmp_path, monkeypatch, capsys):
    real = runner.play

    def flaky(task, *args, **kwargs):
        if task.index == 1:
            raise ValueError("planner exploded")
        return real(task, *args, **kwargs)

    monkeypatch.setattr(runner, "play", flaky)
    args = [
        "--agents",
        "rule-based",
        "--settings",
        "dense-calm-slow",
        "--episodes",
        "3",
        "--low-level",
        "ideal",
    ]
    assert main([*args, "--workers", "1", "--no-progress", "--no-plots", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "episode rule-based|random|dense-calm-slow|1 (seed" in err and "planner exploded" in err
    assert [r["index"] for r in _records(tmp_path)] == [0]  # what finished is kept for --resume


@pytest.mark.slow
def test_scenario_files_and_the_paper_suite_run_once_per_agent(tmp_path):
    path = tmp_path / "my_case.json"
    path.write_text(json.dumps(scenarios.paper_scenario()))
    out = tmp_path / "out"
    assert main(["--agents", "rule-based", "--suite", "paper", str(path), "--episodes", "3", "--low-level", "ideal",
                 "--workers", "1", "--no-plots", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    records = _records(out)
    assert [(r["suite"], r["setting"]) for r in records] == [("file", "my_case"), ("paper", "paper")]
    assert records[0]["metrics"] == records[1]["metrics"]  # the same scenario, the same episode


@pytest.mark.slow
def test_the_real_suite_and_commonroad_files_put_the_recorded_driver_next_to_the_agents(tmp_path):
    pytest.importorskip("commonroad")
    out = tmp_path / "out"
    xml = DATA_DIR / "USA_US101-4_1_T-1.xml"
    assert main(["--agents", "rule-based", "--suite", "real", str(xml), "--low-level", "ideal", "--episodes", "2",
                 "--workers", "1", "--no-plots", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    records = _records(out)
    situations = scenarios.real_situations()
    assert sorted(r["setting"] for r in records if r["suite"] == "real") == sorted(
        s["name"] for s in situations
    )
    assert [r["setting"] for r in records if r["suite"] == "file"] == ["USA_US101-4_1_T-1/389"]  # once: fixed
    md = (out / "summary.md").read_text()
    table = md[md.index("## Recorded traffic") : md.index("## Reproduce")]
    for situation in situations:
        record = next(r for r in records if r["setting"] == situation["name"] and r["suite"] == "real")
        assert record["reference"] == situation["reference"]
        assert record["recording_end"] == situation["recording_end"]
        reference = situation["reference"]
        recorded = (
            "goal {:.1f}–{:.1f}".format(*reference["goal_time"])
            if "goal_time" in reference
            else " / ".join(
                "–" if reference[k] is None else f"{reference[k]:.1f}" for k in ("start", "crossing", "end")
            )
        )
        ttg = record["metrics"]["time_to_goal"]
        agent = (
            "no goal"
            if ttg is None and not record["metrics"]["collision"]
            else (f"{ttg:.2f}" if ttg else "collision")
        )
        row = next(line for line in table.splitlines() if line.startswith(f"| real: {situation['name']} |"))
        assert recorded in row and agent in row
