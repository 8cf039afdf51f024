"""Scenario JSON read/write: round trips, one test per validation rule, file-level errors."""

from __future__ import annotations

import copy
import json
import math
import os
import threading
import time
from pathlib import Path

import pytest

from uav_spline_env.io import (
    ScenarioError,
    load_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_to_dict,
    write_text_atomic,
)
from uav_spline_env.scenarios import suite
from uav_spline_env.world import Box, Cylinder, Scenario

VALID = {
    "name": "t",
    "bounds": [[0, 2000], [0, 2000], [0, 500]],
    "start": [0, 0, 20],
    "goal": [2000, 1800, 200],
    "buffer": 5.0,
    "obstacles": [
        {"type": "cylinder", "center": [500, 500], "radius": 30, "z": [0, 300]},
        {"type": "box", "min": [1000, 900, 0], "max": [1100, 1000, 250]},
    ],
    "waypoints": [[0, 0, 20], [1000, 1500, 200], [2000, 1800, 200]],
}


def write(tmp_path: Path, data: object, name: str = "x.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def refused(tmp_path: Path, data: object, *fragments: str) -> str:
    """Load ``data`` from ``x.json``, expect ScenarioError naming the file and ``fragments``."""
    path = write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: ")
    for fragment in fragments:
        assert fragment in msg, msg
    return msg


def edited(**changes: object) -> dict:
    data = copy.deepcopy(VALID)
    for key, value in changes.items():
        if value is ...:
            del data[key]
        else:
            data[key] = value
    return data


def with_obstacle(index: int, obstacle: dict) -> dict:
    """VALID with extra harmless obstacles so that ``obstacle`` sits at ``index``."""
    data = copy.deepcopy(VALID)
    filler = {"type": "box", "min": [1500, 100, 0], "max": [1550, 150, 50]}
    while len(data["obstacles"]) < index:
        data["obstacles"].append(copy.deepcopy(filler))
    data["obstacles"].insert(index, obstacle)
    return data


# --- valid files and round trips -------------------------------------------------------------


def test_load_valid(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, VALID))
    assert s.name == "t"
    assert s.bounds == ((0.0, 2000.0), (0.0, 2000.0), (0.0, 500.0))
    assert s.start == (0.0, 0.0, 20.0) and s.goal == (2000.0, 1800.0, 200.0)
    assert s.obstacles == (
        Cylinder(center=(500.0, 500.0), radius=30.0, z=(0.0, 300.0)),
        Box(min=(1000.0, 900.0, 0.0), max=(1100.0, 1000.0, 250.0)),
    )
    assert s.waypoints is not None and len(s.waypoints) == 3
    assert all(isinstance(v, float) for v in s.start)


def test_defaults(tmp_path: Path) -> None:
    data = edited(name=..., buffer=..., obstacles=..., waypoints=...)
    s = load_scenario(write(tmp_path, data, "my-case.json"))
    assert s.name == "my-case"  # the file stem
    assert s.buffer == 5.0
    assert s.obstacles == ()
    assert s.waypoints is None


def test_documented_extra_keys_allowed(tmp_path: Path) -> None:
    data = edited(description="a test")
    data["obstacles"][0]["label"] = "tower A"
    s = load_scenario(write(tmp_path, data))
    assert len(s.obstacles) == 2


def test_to_dict_is_plain_json_and_omits_missing_waypoints() -> None:
    s = scenario_from_dict(edited(waypoints=...))
    d = scenario_to_dict(s)
    assert "waypoints" not in d
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert isinstance(d["bounds"], list) and isinstance(d["bounds"][0], list)
    assert scenario_from_dict(d) == s


@pytest.mark.parametrize("scenario", suite("default"), ids=lambda s: s.name)
def test_round_trip_every_suite_scenario(tmp_path: Path, scenario: Scenario) -> None:
    path = tmp_path / f"{scenario.name}.json"
    save_scenario(scenario, path)
    loaded = load_scenario(path)
    assert loaded == scenario
    assert loaded.obstacles == scenario.obstacles


def test_round_trip_with_waypoints(tmp_path: Path) -> None:
    s = scenario_from_dict(VALID)
    save_scenario(s, tmp_path / "new" / "folder" / "w.json")  # parents are created
    assert load_scenario(tmp_path / "new" / "folder" / "w.json") == s


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path: Path) -> None:
    s = scenario_from_dict(VALID)
    path = tmp_path / "a.json"
    path.write_text("old", encoding="utf-8")
    save_scenario(s, path)
    assert load_scenario(path) == s
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_save_refuses_invalid_scenario_and_keeps_old_file(tmp_path: Path) -> None:
    bad = Scenario(name="bad", bounds=((0, 10), (0, 10), (0, 10)), start=(0, 0, 0), goal=(20, 5, 5))
    path = tmp_path / "bad.json"
    path.write_text("old", encoding="utf-8")
    with pytest.raises(ScenarioError, match="goal: inside the airspace bounds required"):
        save_scenario(bad, path)
    assert path.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["bad.json"]


def test_a_repeated_key_is_named_by_its_field_path(tmp_path: Path) -> None:
    text = json.dumps(VALID).replace('"radius": 30', '"radius": 30, "radius": 3')
    path = tmp_path / "x.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"x.json: obstacles\[0\].radius: duplicate key"):
        load_scenario(path)


def test_a_file_that_is_no_regular_file_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "f.json"
    os.mkfifo(fifo)  # reading would wait for a writer forever

    def writer() -> None:  # so that a loader that reads it fails this test instead of hanging
        time.sleep(5)
        with open(fifo, "w") as fh:
            fh.write("{}")

    threading.Thread(target=writer, daemon=True).start()
    with pytest.raises(ScenarioError, match="f.json: file: cannot read .not a regular file"):
        load_scenario(fifo)


def test_a_name_of_lone_surrogates_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    path.write_text(json.dumps(VALID).replace('"name": "t"', '"name": "x\\udc80y"'))
    with pytest.raises(ScenarioError, match="x.json: name: must be valid Unicode text"):
        load_scenario(path)


def test_atomic_writes_take_a_name_up_to_the_file_system_limit(tmp_path: Path) -> None:
    target = tmp_path / ("n" * 250 + ".json")  # 255 bytes: the temporary name is cut short
    write_text_atomic(target, "{}")
    assert target.read_text() == "{}" and [p.name for p in tmp_path.iterdir()] == [target.name]


def test_source_names_dict_errors() -> None:
    with pytest.raises(ScenarioError, match=r"^<dict>: start: must be a list of 3 numbers"):
        scenario_from_dict(edited(start=[0, 0]))
    with pytest.raises(ScenarioError, match=r"^here: goal:"):
        scenario_from_dict(edited(goal="x"), source="here")


def test_scenario_error_is_value_error() -> None:
    assert issubclass(ScenarioError, ValueError)


# --- file-level errors ---------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.json"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: file: cannot read")


def test_invalid_json(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    path.write_text('{"bounds": [[0, 1], [0, 1], [0, 1]],\n "start": [0, 0 0]}', encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: json: invalid JSON at line 2")
    assert "\n" not in msg


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match="x.json: "):
        load_scenario(path)


def test_duplicate_key(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    text = json.dumps(VALID)[:-1] + ', "buffer": 7}'
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError, match='x.json: buffer: duplicate key'):
        load_scenario(path)


def test_top_level_not_object(tmp_path: Path) -> None:
    refused(tmp_path, [1, 2], "top level: must be a JSON object, got list")


# --- validation rules, one each ------------------------------------------------------------


@pytest.mark.parametrize("key", ["bounds", "start", "goal"])
def test_missing_required_field(tmp_path: Path, key: str) -> None:
    refused(tmp_path, edited(**{key: ...}), f": {key}: missing required field")


def test_unknown_top_level_key(tmp_path: Path) -> None:
    refused(tmp_path, edited(colour="red"), ": colour: unknown field")


def test_unknown_obstacle_key(tmp_path: Path) -> None:
    obstacle = {"type": "box", "min": [100, 900, 0], "max": [200, 1000, 50], "colour": "red"}
    refused(tmp_path, with_obstacle(3, obstacle), "obstacles[3].colour: unknown field")


def test_cylinder_keys_refused_on_box(tmp_path: Path) -> None:
    obstacle = {"type": "box", "min": [100, 900, 0], "max": [200, 1000, 50], "radius": 3}
    refused(tmp_path, with_obstacle(2, obstacle), "obstacles[2].radius: unknown field")


@pytest.mark.parametrize("kind", ["sphere", ["box"], 3])
def test_unknown_obstacle_type(tmp_path: Path, kind: object) -> None:
    refused(tmp_path, with_obstacle(2, {"type": kind}), "obstacles[2].type: unknown obstacle")


def test_missing_obstacle_type(tmp_path: Path) -> None:
    refused(tmp_path, with_obstacle(1, {"radius": 3}), "obstacles[1].type: missing")


def test_missing_obstacle_field(tmp_path: Path) -> None:
    obstacle = {"type": "cylinder", "center": [300, 900], "z": [0, 10]}
    refused(tmp_path, with_obstacle(2, obstacle), "obstacles[2].radius: missing required field")


def test_obstacle_not_object(tmp_path: Path) -> None:
    refused(tmp_path, with_obstacle(2, [1, 2]), "obstacles[2]: must be an object, got list")


def test_obstacles_not_list(tmp_path: Path) -> None:
    refused(tmp_path, edited(obstacles={"a": 1}), ": obstacles: must be a list")


def test_obstacle_label_must_be_string(tmp_path: Path) -> None:
    obstacle = {"type": "box", "min": [100, 900, 0], "max": [200, 1000, 50], "label": 3}
    refused(tmp_path, with_obstacle(2, obstacle), "obstacles[2].label: must be a string")


def test_description_must_be_string(tmp_path: Path) -> None:
    refused(tmp_path, edited(description=[1]), ": description: must be a string")


@pytest.mark.parametrize("radius", [-4, 0])
def test_non_positive_radius(tmp_path: Path, radius: float) -> None:
    obstacle = {"type": "cylinder", "center": [300, 900], "radius": radius, "z": [0, 10]}
    refused(
        tmp_path,
        with_obstacle(2, obstacle),
        f"obstacles[2].radius: must be a positive number, got {radius}",
    )


def test_box_min_not_below_max(tmp_path: Path) -> None:
    obstacle = {"type": "box", "min": [120, 900, 0], "max": [100, 1000, 50]}
    refused(
        tmp_path,
        with_obstacle(3, obstacle),
        "obstacles[3].max: box min must be < max on every axis (x: 120.0 >= 100.0)",
    )


def test_box_empty_on_z(tmp_path: Path) -> None:
    obstacle = {"type": "box", "min": [100, 900, 50], "max": [200, 1000, 50]}
    refused(tmp_path, with_obstacle(2, obstacle), "obstacles[2].max:", "(z: 50.0 >= 50.0)")


@pytest.mark.parametrize("z", [[300, 100], [100, 100]])
def test_cylinder_z_range_reversed_or_empty(tmp_path: Path, z: list) -> None:
    obstacle = {"type": "cylinder", "center": [300, 900], "radius": 5, "z": z}
    refused(tmp_path, with_obstacle(2, obstacle), "obstacles[2].z: cylinder z-range")


@pytest.mark.parametrize("center", [[300], [300, "a"], [300, True], "300,900"])
def test_cylinder_center_shape(tmp_path: Path, center: object) -> None:
    obstacle = {"type": "cylinder", "center": center, "radius": 5, "z": [0, 10]}
    refused(
        tmp_path, with_obstacle(2, obstacle), "obstacles[2].center: must be a list of 2 numbers"
    )


@pytest.mark.parametrize("value", [[0, 0], [0, 0, 20, 1], "0,0,20", [0, None, 20], None])
def test_start_shape(tmp_path: Path, value: object) -> None:
    refused(tmp_path, edited(start=value), ": start: must be a list of 3 numbers")


def test_bool_is_not_a_number(tmp_path: Path) -> None:
    refused(tmp_path, edited(goal=[2000, 1800, True]), ": goal: must be a list of 3 numbers")
    refused(tmp_path, edited(buffer=True), ": buffer: must be a number >= 0, got true")
    obstacle = {"type": "cylinder", "center": [300, 900], "radius": True, "z": [0, 10]}
    refused(tmp_path, with_obstacle(2, obstacle), "obstacles[2].radius: must be a positive")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_refused(tmp_path: Path, bad: float) -> None:
    # json.dumps writes NaN / Infinity, which Python's json.loads accepts: the validator refuses.
    refused(tmp_path, edited(start=[0, bad, 20]), ": start: must be a list of 3 numbers")
    refused(tmp_path, edited(buffer=bad), ": buffer: must be a number >= 0")
    obstacle = {"type": "box", "min": [100, 900, 0], "max": [200, bad, 50]}
    refused(tmp_path, with_obstacle(4, obstacle), "obstacles[4].max: must be a list of 3")
    refused(tmp_path, edited(bounds=[[0, 2000], [0, bad], [0, 500]]), ": bounds[1]: ")


def test_huge_integer_refused(tmp_path: Path) -> None:
    refused(tmp_path, edited(buffer=10**400), ": buffer: must be a number >= 0")


def test_astronomic_numbers_refused(tmp_path: Path) -> None:
    # Finite, but their squared distances overflow: refused up front, in one line.
    refused(tmp_path, edited(bounds=[[0, 1e300], [0, 2000], [0, 500]]),
            ": bounds[0]: must be within +-1e+07 m, got 1e+300")
    obstacle = {"type": "cylinder", "center": [300, 900], "radius": 1e12, "z": [0, 10]}
    refused(tmp_path, with_obstacle(1, obstacle), "obstacles[1].radius: must be within")


@pytest.mark.parametrize(
    ("bounds", "field"),
    [
        ([[0, 2000], [0, 2000]], "bounds: must be a list of 3"),
        ("box", "bounds: must be a list of 3"),
        ([[0, 2000], [0, 2000], [0]], "bounds[2]: must be a list of 2 numbers"),
        ([[0, 2000], [2000, 0], [0, 500]], "bounds[1]: y: lo must be < hi"),
        ([[0, 2000], [0, 2000], [500, 500]], "bounds[2]: z: lo must be < hi"),
    ],
)
def test_bounds_shape_and_order(tmp_path: Path, bounds: object, field: str) -> None:
    refused(tmp_path, edited(bounds=bounds), f": {field}")


def test_goal_equal_to_start_refused(tmp_path: Path) -> None:
    refused(tmp_path, edited(goal=[0, 0, 20]), ": goal: must differ from start, got [0, 0, 20]")


def test_waypoint_outside_the_airspace_refused(tmp_path: Path) -> None:
    track = [[0, 0, 20], [1000, 2500, 100], [2000, 1800, 200]]
    refused(tmp_path, edited(waypoints=track),
            ": waypoints[1]: inside the airspace bounds required, got [1000, 2500, 100]")


def test_negative_buffer(tmp_path: Path) -> None:
    refused(tmp_path, edited(buffer=-1), ": buffer: must be a number >= 0, got -1")


def test_zero_buffer_allowed(tmp_path: Path) -> None:
    assert load_scenario(write(tmp_path, edited(buffer=0))).buffer == 0.0


@pytest.mark.parametrize("name", ["", "  ", 3, None])
def test_bad_name(tmp_path: Path, name: object) -> None:
    refused(tmp_path, edited(name=name), ": name: must be a non-empty string")


def test_goal_outside_bounds(tmp_path: Path) -> None:
    refused(
        tmp_path,
        edited(goal=[2100, 1800, 200]),
        ": goal: inside the airspace bounds required, got [2100, 1800, 200]",
    )


def test_start_outside_bounds_below_floor(tmp_path: Path) -> None:
    refused(tmp_path, edited(start=[0, 0, -1]), ": start: inside the airspace bounds required")


def test_start_on_boundary_allowed(tmp_path: Path) -> None:
    assert load_scenario(write(tmp_path, edited(start=[0, 0, 0]))).start == (0.0, 0.0, 0.0)


def test_start_within_buffer_of_obstacle(tmp_path: Path) -> None:
    # Box face at x = 2.3 + 0 -> start (0, 0, 20) has clearance 2.3 m along x.
    obstacle = {"type": "box", "min": [2.3, -50, 0], "max": [60, 50, 100]}
    refused(
        tmp_path,
        with_obstacle(4, obstacle),
        ": start: within buffer (5 m) of obstacles[4] (clearance 2.3 m)",
    )


def test_goal_within_buffer_of_cylinder_exact_distance(tmp_path: Path) -> None:
    # Goal (2000, 1800, 200): cylinder top at z = 190 directly below -> clearance exactly 10 m.
    obstacle = {"type": "cylinder", "center": [2000, 1800], "radius": 50, "z": [0, 190]}
    assert load_scenario(write(tmp_path, with_obstacle(2, obstacle))).goal[2] == 200.0
    refused(
        tmp_path,
        edited(buffer=10.5, obstacles=[obstacle]),
        ": goal: within buffer (10.5 m) of obstacles[0] (clearance 10.0 m)",
    )


def test_start_inside_obstacle(tmp_path: Path) -> None:
    obstacle = {"type": "cylinder", "center": [0, 0], "radius": 30, "z": [0, 100]}
    refused(tmp_path, with_obstacle(1, obstacle), ": start: within buffer (5 m) of obstacles[1]")


def test_clearance_exactly_buffer_allowed(tmp_path: Path) -> None:
    obstacle = {"type": "box", "min": [5, -50, 0], "max": [60, 50, 100]}
    load_scenario(write(tmp_path, with_obstacle(0, obstacle)))


@pytest.mark.parametrize(
    ("waypoints", "field"),
    [
        ([[0, 0, 20]], "waypoints: must be a list of >= 2 points"),
        (None, "waypoints: must be a list of >= 2 points"),
        ({"a": 1}, "waypoints: must be a list of >= 2 points"),
        ([[0, 0, 20], [1, 2], [3, 4, 5]], "waypoints[1]: must be a list of 3 numbers"),
        ([[0, 0, 20], [1, 2, 3], [3, 4, math.nan]], "waypoints[2]: must be a list of 3 numbers"),
    ],
)
def test_waypoints(tmp_path: Path, waypoints: object, field: str) -> None:
    refused(tmp_path, edited(waypoints=waypoints), f": {field}")


def test_messages_have_the_documented_shape(tmp_path: Path) -> None:
    msg = refused(tmp_path, with_obstacle(3, {"type": "cylinder"}), "obstacles[3].center")
    source, field, problem = msg.split(": ", 2)
    assert source.endswith("x.json") and field == "obstacles[3].center" and problem
