"""Recorded traffic: the CommonRoad importer on every shipped NGSIM US-101 file, what it leaves out
and why, its horizon and lateral positions, and its errors.

Each shipped file is imported once (a module-scoped fixture). Expectations on the road are
computed here from the recordings with commonroad-io and shapely directly (not with the importer's
own projection), then compared with what the importer made of them.
"""

from __future__ import annotations

import gzip
import json
import re

import numpy as np
import pytest

pytest.importorskip("commonroad")

from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad.common.util import FileFormat  # noqa: E402
from shapely.geometry import LineString, Point  # noqa: E402

from hmdp_gym.constants import LANE_WIDTH  # noqa: E402
from hmdp_gym.scenarios import NoLaneChangeError, from_commonroad, parse_scenario, shipped_files  # noqa: E402
from hmdp_gym.scenarios import commonroad_situations as situations_module  # noqa: E402
from hmdp_gym.scenarios.commonroad import (  # noqa: E402
    DATA_DIR,
    ImportNote,
    imported,
    real_situations,
    shipped_file,
)
from hmdp_gym.scenarios.commonroad_table import MARKERS, table  # noqa: E402

FILES = {situations_module.shipped_stem(path): path for path in shipped_files()}
SHORT = "USA_US101-3_3_T-1"  # 3.1 s of recording
PAIR = "USA_US101-3_1_T-1"  # a planning problem and two recorded lane changes, to the right and the left


@pytest.fixture(scope="module")
def recordings() -> dict:
    """Every shipped file, imported once with the default horizon: path -> its Recording."""
    return {path: imported(path, []) for path in FILES.values()}


@pytest.fixture(scope="module")
def found(recordings) -> dict[str, list[dict]]:
    """Stem -> the file's situations."""
    return {situations_module.shipped_stem(path): r.found for path, r in recordings.items()}


def _open(path):
    data = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
    return CommonRoadFileReader(data, FileFormat.XML).open()


def _chain(network, lanelet_id: int) -> list[int]:
    """The lanelets of the lane a lanelet is on, predecessors first."""
    lanelet = network.find_lanelet_by_id(lanelet_id)
    while lanelet.predecessor:
        lanelet = network.find_lanelet_by_id(lanelet.predecessor[0])
    chain = [lanelet.lanelet_id]
    while lanelet.successor:
        lanelet = network.find_lanelet_by_id(lanelet.successor[0])
        chain.append(lanelet.lanelet_id)
    return chain


def _line(network, chain: list[int], side: str) -> LineString:
    return LineString(np.vstack([getattr(network.find_lanelet_by_id(i), f"{side}_vertices") for i in chain]))


def _states(obstacle) -> list:
    return [obstacle.initial_state] + list(obstacle.prediction.trajectory.state_list)


def _ids(description: str) -> tuple[list[int], list[int]]:
    """The ego's and the target lane's lanelets, as the situation's description names them."""
    lanes = re.findall(r"lanelets \[([\d, ]+)\]", description)
    return [int(i) for i in lanes[0].split(",")], [int(i) for i in lanes[1].split(",")]


def _rightwards(network, lanelet_id: int) -> list[int]:
    """The heads of the lanes to the right of a lanelet's lane, nearest first (a lane's right
    neighbour: the lane of any of its lanelets' right neighbour)."""
    found, chain = [], _chain(network, lanelet_id)
    while True:
        rights = [network.find_lanelet_by_id(i) for i in chain]
        rights = [x.adj_right for x in rights if x.adj_right is not None and x.adj_right_same_direction]
        if not rights:
            return found
        chain = _chain(network, rights[0])
        found.append(chain[0])


# ----------------------------------------------------------------------------- every shipped file
def test_the_shipped_files_and_their_provenance_ship_with_the_package():
    names = sorted(p.name for p in DATA_DIR.iterdir())
    provenance = (DATA_DIR / "provenance.tsv").read_text().splitlines()
    gzipped = [line.split("\t")[0] + ".gz" for line in provenance[1:]]
    licences = {line.split("\t")[5] for line in provenance[1:]}
    assert len(gzipped) == 34 and all(name in names for name in gzipped)
    assert all(name in names for name in licences)
    assert [name for name in names if name.endswith(".xml")] == [
        "USA_US101-3_1_T-1.xml", "USA_US101-3_3_T-1.xml", "USA_US101-4_1_T-1.xml", "USA_US101-5_1_T-1.xml",
    ]  # fmt: skip
    assert len(shipped_files()) == 38 and shipped_file("USA_US101-13_5_I-1-1").name.endswith(".cr.xml.gz")
    readme = (DATA_DIR / "README.md").read_text()
    assert "NGSIM" in readme and all(name in readme for name in gzipped)


def test_the_manuals_table_is_what_the_importer_finds(recordings):
    manual = (DATA_DIR.parents[3] / "docs" / "scenarios.md").read_text()
    written = manual[manual.index(MARKERS[0]) + len(MARKERS[0]) : manual.index(MARKERS[1])].strip()
    assert written == table(recordings), "run: python -m hmdp_gym.scenarios.commonroad_table --write"
    assert "38 files, 95 situations: 15 planning problems and 80 recorded vehicles' lane changes" in written


def test_every_situation_is_a_valid_scenario_of_the_new_schema(found):
    total = 0
    for stem, situations in found.items():
        for situation in situations:
            scenario = parse_scenario(situation, path=situation["name"])
            assert situation["name"].startswith(f"{stem}/")
            assert 2 <= scenario.lanes_count <= 5 and abs(scenario.target_lane - scenario.ego_lane) == 1
            assert all(v.behavior == "replay" and v.trajectory.y is not None for v in scenario.vehicles)
            assert scenario.duration == max(scenario.recording_end, 10.0)
            total += 1
    assert total == 95  # today's importer: 70 in these files (67 in the 34 gzipped ones, by the issue)
    assert not found["USA_US101-5_1_T-1"] and not found["USA_US101-3_2_S-1"]


def test_from_commonroad_is_what_the_fixture_imported_and_a_file_without_situations_says_why(found):
    assert from_commonroad(FILES[PAIR], report=[]) == found[PAIR]
    path = FILES["USA_US101-5_1_T-1"]
    with pytest.raises(NoLaneChangeError, match=rf"{re.escape(str(path))}: no lane change in it"):
        from_commonroad(path, report=[])


def test_every_kept_lane_around_the_ego_and_right_changes_stay_right_changes(recordings, found):
    rights = 0
    for stem, situations in found.items():
        network = recordings[FILES[stem]].scenario.lanelet_network  # as commonroad-io read it
        heads = sorted({_chain(network, x.lanelet_id)[0] for x in network.lanelets})
        for situation in situations:
            ego_lanes, target_lanes = _ids(situation["description"])
            right = _chain(network, target_lanes[0])[0] in _rightwards(network, ego_lanes[0])
            ego = situation["ego"]
            assert ego["target_lane"] == ego["lane"] + (-1 if right else 1), situation["name"]
            rights += right
            # the kept lanes: five of the six, centred on the ego's lane as far as the edges allow
            on_right = len(_rightwards(network, ego_lanes[0]))
            count = min(len(heads), 5)
            assert situation["lanes_count"] == count
            assert ego["lane"] == on_right - max(0, min(on_right - 2, len(heads) - count))
    assert rights > 10


def test_the_ego_starts_where_and_as_fast_as_the_recording_has_it(found):
    for stem in (PAIR, SHORT, "USA_US101-22_1_T-1"):
        scenario, problems = _open(FILES[stem])
        network = scenario.lanelet_network
        for situation in found[stem]:
            ident = situation["name"].split("/")[1]
            step = round(situation["reference"]["recording_start"] / scenario.dt)
            if int(ident.split("-")[0]) in problems.planning_problem_dict:
                state = problems.planning_problem_dict[int(ident)].initial_state
            else:
                obstacle = scenario.obstacle_by_id(int(ident.split("-")[0]))
                state = next(s for s in _states(obstacle) if s.time_step == step)
                assert all(v["name"].split("#")[0] != ident.split("-")[0] for v in situation["vehicles"])
                reference = situation["reference"]
                assert reference["start"] >= 2.0 - 1e-9 or step == _states(obstacle)[0].time_step
                assert reference["start"] < reference["crossing"]
            chain, _ = _ids(situation["description"])
            centre = _line(network, chain, "center")
            assert abs(centre.project(Point(state.position)) - situation["ego"]["x"]) < 0.5
            assert abs(state.velocity - situation["ego"]["speed"]) < 0.2


# ----------------------------------------------------------------------------- lateral positions
def test_a_traffic_vehicles_lane_change_is_one_vehicle_whose_y_crosses_the_lane_line(found):
    """In the planning problem of 3_1 (lanelet 31 -> 33, to the right), vehicle 397 moves from 31 to
    33 too: one vehicle, from lane 4 to lane 3, its y crossing 3.5 lane widths where the recording
    puts its centre into lanelet 33's lane; y is the fraction between the recorded bounds."""
    scenario, _ = _open(FILES[PAIR])
    network = scenario.lanelet_network
    situation = next(s for s in found[PAIR] if s["name"].endswith("/396"))
    (vehicle,) = [v for v in situation["vehicles"] if v["name"].startswith("397")]
    samples = np.array(vehicle["trajectory"])
    assert vehicle["lane"] == situation["ego"]["lane"] == 4 and situation["ego"]["target_lane"] == 3
    target = {i for i in _chain(network, 33)}
    states = {s.time_step: s for s in _states(scenario.obstacle_by_id(397))}
    crossing = next(
        k for k in sorted(states) if set(network.find_lanelet_by_position([states[k].position])[0]) & target
    )
    t = np.round(samples[:, 0] / scenario.dt).astype(int)
    line = 3.5 * LANE_WIDTH
    assert (samples[t < crossing, 3] > line - 0.05).all() and (samples[t >= crossing, 3] < line + 0.05).all()
    assert samples[0, 3] > 3.75 * LANE_WIDTH and samples[-1, 3] < 3.25 * LANE_WIDTH  # settled, then settled
    for k in (0, len(samples) // 2, len(samples) - 1):
        state = states[int(t[k])]
        lane = 4 if t[k] < crossing else 3
        chain = _chain(network, 31 if lane == 4 else 33)
        point = Point(state.position)
        to_right, to_left = (_line(network, chain, side).distance(point) for side in ("right", "left"))
        assert samples[k, 3] == pytest.approx(
            (lane + to_right / (to_right + to_left) - 0.5) * LANE_WIDTH, abs=1e-4
        )
    assert vehicle["exit"] is None  # recorded to the recording's end: it goes on


def test_vehicles_enter_and_exit_where_they_enter_and_leave_the_kept_lanes(found):
    for situation in found[PAIR] + found["USA_US101-22_1_T-1"]:
        scenario = parse_scenario(situation)
        for vehicle in scenario.vehicles:
            ys = vehicle.trajectory.y
            assert -0.5 * LANE_WIDTH <= min(ys) and max(ys) <= (scenario.lanes_count - 0.5) * LANE_WIDTH
            recorded_to_the_end = vehicle.trajectory.times[-1] == pytest.approx(scenario.recording_end)
            assert (vehicle.exit == float("inf")) == recorded_to_the_end
            assert vehicle.lane == round(ys[0] / LANE_WIDTH)


# ----------------------------------------------------------------------------- the horizon
def test_a_short_recording_is_extended_to_the_horizon(found):
    (situation,) = found[SHORT]  # vehicle 394's change; the recording ends 3.1 s in
    assert situation["recording_end"] == pytest.approx(3.1 - situation["reference"]["recording_start"])
    assert situation["duration"] == 10.0
    longer = from_commonroad(FILES[SHORT], report=[], horizon=20.0)[0]
    assert longer["duration"] == 20.0 and longer["recording_end"] == situation["recording_end"]
    scenario = parse_scenario(situation)
    assert all(v.exit == float("inf") for v in scenario.vehicles)  # all recorded to the end: they go on


def test_a_situation_whose_vehicle_would_drive_off_a_lane_that_ends_is_not_extended(monkeypatch):
    """If every lane but the ego's ended 5 m past the recorded leader, the vehicles going on in
    them would drive off their lane's end within the horizon: the situation is left out."""
    path = FILES[SHORT]
    (situation,) = from_commonroad(path, report=[])
    x_end = max(v["trajectory"][-1][1] for v in situation["vehicles"])
    real_end = situations_module.lane_end

    def shortened(lanes, lane, reference):
        return real_end(lanes, lane, reference) if lane == reference else x_end + 5.0

    monkeypatch.setattr(situations_module, "lane_end", shortened)
    notes: list[str] = []
    with pytest.raises(NoLaneChangeError, match="cannot be extended"):
        from_commonroad(path, report=notes)
    assert re.match(
        rf"{re.escape(str(path))}: situation {SHORT}/394: the recording ends 3\.1 s in and cannot be extended: "
        r"vehicle \d+ would drive off the end of lanelets \[[\d, ]+\] \(",
        notes[-1],
    )
    assert len(from_commonroad(path, report=[], horizon=1.0)) == 1  # nothing to extend


# ----------------------------------------------------------------------------- robust per situation
def test_a_planning_problem_across_non_neighbouring_lanes_is_left_out_and_the_rest_kept(recordings, found):
    path = FILES["USA_US101-22_1_T-1"]
    assert recordings[path].notes.made[0] == (
        f"{path}: planning problem 686: moves from lanelets [21, 20, 19] to lanelets [29, 46, 28], "
        "which are not neighbouring lanes: left out"
    )
    assert len(found["USA_US101-22_1_T-1"]) == 10 and "USA_US101-22_1_T-1/645-2" in {
        s["name"] for s in found["USA_US101-22_1_T-1"]
    }


def test_a_set_based_file_names_its_obstacles_and_says_why_nothing_is_left(recordings):
    path = FILES["USA_US101-3_2_S-1"]
    notes = recordings[path].notes.made
    assert (
        sum("a set-based prediction (occupancy sets, no recorded trajectory): left out" in n for n in notes)
        == 33
    )
    assert notes[0].startswith(f"{path}: vehicle 298: a set-based prediction")
    with pytest.raises(NoLaneChangeError, match=rf"{re.escape(str(path))}: no lane change in it: nothing that can be mapped: vehicles 298, 302, "):  # fmt: skip
        from_commonroad(path, report=[])


def test_one_set_based_obstacle_is_left_out_and_the_rest_of_the_file_kept(tmp_path, found):
    from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
    from commonroad.prediction.prediction import SetBasedPrediction

    scenario, problems = _open(FILES[PAIR])
    obstacle = scenario.obstacle_by_id(302)
    occupancies = obstacle.prediction.occupancy_set
    obstacle.prediction = SetBasedPrediction(occupancies[0].time_step, occupancies)
    path = tmp_path / f"{PAIR}.xml"
    CommonRoadFileWriter(scenario, problems, "test", "test", "test", set(), file_format=FileFormat.XML).write_to_file(
        str(path), OverwriteExistingFile.ALWAYS
    )  # fmt: skip
    notes: list[str] = []
    situations = from_commonroad(path, report=notes)
    assert (
        f"{path}: vehicle 302: a set-based prediction (occupancy sets, no recorded trajectory): left out"
        in notes
    )
    assert [s["name"] for s in situations] == [s["name"] for s in found[PAIR]]
    assert all(v["name"] != "302" for s in situations for v in s["vehicles"])


def test_lanes_that_are_not_neighbours_leave_out_that_change_only(tmp_path):
    """Without the adjacency of lanelets 33/35 and 27/26, vehicle 394's move is not between neighbours."""
    text = FILES[PAIR].read_text()
    for side, ref in (("Right", 35), ("Right", 26), ("Left", 33), ("Left", 27)):
        text, count = re.subn(rf'\s*<adjacent{side} drivingDir="same" ref="{ref}"/>', "", text)
        assert count == 1
    path = tmp_path / "cut.xml"
    path.write_text(text)
    notes: list[str] = []
    assert [s["name"] for s in from_commonroad(path, report=notes)] == ["cut/396", "cut/397"]
    assert f"{path}: vehicle 394: moves from lanelets [35, 26] to lanelets [33, 27], which are not neighbouring lanes" in " ".join(notes)  # fmt: skip


def test_a_change_begun_before_the_recording_is_a_note_and_without_a_report_a_warning():
    path = FILES["USA_US101-4_1_T-1"]
    with pytest.warns(ImportNote, match=re.escape(f"{path}: vehicle 373: its change from lanelets [12, 13] to lanelets [15, 16] began before the recording: left out")):  # fmt: skip
        assert [s["name"] for s in from_commonroad(path)] == ["USA_US101-4_1_T-1/389"]


def _with_nan(tmp_path, tag: str):
    text = FILES[PAIR].read_text()
    start = text.index(f"<{tag}>", text.index("<trajectory>", text.index('<obstacle id="302">')))
    if tag == "x":
        start = text.index("<x>", start + 1)
    path = tmp_path / "nan.xml"
    path.write_text(text[: start + 3] + "nan" + text[text.index(f"</{tag}>", start) :])
    return path


def test_a_vehicle_with_a_nan_coordinate_is_named_and_left_out(tmp_path, found):
    path = _with_nan(tmp_path, "x")
    notes: list[str] = []
    situations = from_commonroad(path, report=notes)
    assert notes[0].startswith(
        f"{path}: vehicle 302: its state at time step 2 is not finite (position [nan, "
    )
    assert [s["name"].split("/")[1] for s in situations] == [s["name"].split("/")[1] for s in found[PAIR]]


def test_the_benchmark_collects_the_notes_of_a_file(tmp_path):
    from agents.evaluation import tasks

    path = _with_nan(tmp_path, "y")
    assert sorted(tasks.commonroad_settings(str(path))) == ["nan/394", "nan/396", "nan/397"]
    assert any("vehicle 302: its state at time step 1 is not finite" in n for n in tasks.import_notes())


def test_real_situations_notes_the_shipped_files_without_one(monkeypatch):
    from hmdp_gym.scenarios import commonroad

    monkeypatch.setattr(commonroad, "shipped_files", lambda: [FILES[SHORT], FILES["USA_US101-5_1_T-1"]])
    notes: list[str] = []
    assert [s["name"] for s in real_situations(report=notes)] == [f"{SHORT}/394"]
    assert notes == [
        f"{FILES['USA_US101-5_1_T-1']}: no situation: no lane change in it: no planning problem has its goal "
        "in a lane next to its initial one, and none of its 25 recorded vehicles moves into a neighbouring "
        "lane with its change begun inside the recording"
    ]


def test_the_benchmark_writes_the_notes_into_run_json(tmp_path):
    from agents.evaluation.cli import main

    path = _with_nan(tmp_path, "y")
    out = tmp_path / "out"
    assert main(["--agents", "rule-based", "--suite", str(path), "--low-level", "ideal", "--workers", "1",
                 "--no-plots", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    run = json.loads((out / "run.json").read_text())
    assert any("vehicle 302: its state at time step 1 is not finite" in n for n in run["import_notes"])


def test_a_recorded_situation_runs_in_the_env(found):
    import gymnasium as gym

    import hmdp_gym
    from hmdp_gym.hmdp import Mode

    situation = next(s for s in found[PAIR] if s["name"].endswith("/396"))
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": situation, "low_level": "ideal"})
    env.reset(seed=0)
    for _ in range(5):
        env.step(int(Mode.BRAKING))
    env.close()


# ----------------------------------------------------------------------------- errors name the file
def test_what_is_not_a_commonroad_file_is_named(tmp_path):
    missing = tmp_path / "missing.xml"
    with pytest.raises(ValueError, match=rf"{re.escape(str(missing))}: no such CommonRoad file"):
        from_commonroad(missing)
    for name, text in (("plain.xml", "<road><lane/></road>"), ("scenario.xml", json.dumps({"ego": {}}))):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ValueError, match=rf"{re.escape(str(path))}: not a CommonRoad scenario file"):
            from_commonroad(path)
    broken = tmp_path / "broken.xml.gz"
    broken.write_bytes(b"not gzip")
    with pytest.raises(ValueError, match=rf"{re.escape(str(broken))}: not a CommonRoad scenario file"):
        from_commonroad(broken)
