"""Scenario files: every shipped one loads; mistakes give one clear line naming file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.sim.scenario import list_scenarios, load_scenario
from shared.config import ConfigError

SHIPPED = ("head_on", "crossing", "overtaking", "dense_group", "standing_group", "crowd30")

GOOD = """
name = "t"
duration_s = 10.0
seed = 3

[robot]
start_m = [0.0, 0.0]
goal_m = [5.0, 0.0]

[[pedestrians]]
start_m = [5.0, 0.0]
goal_m = [0.0, 0.0]
speed_mps = 1.0
"""


def test_every_shipped_scenario_loads() -> None:
    assert set(SHIPPED) <= set(list_scenarios())
    for name in SHIPPED:
        sc = load_scenario(name)
        assert sc.name == name and sc.duration_s > 0 and sc.pedestrians
        assert sc.robot.start_m != sc.robot.goal_m


def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return str(path)


def test_a_good_file_loads(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, GOOD))
    assert sc.seed == 3 and sc.pedestrians[0].speed_mps == 1.0 and sc.pedestrians[0].start_time_s == 0.0


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("speed_mps = 1.0", 'speed_mps = "fast"', r"pedestrians.*speed_mps.*expected float, got str"),
        ("duration_s = 10.0", 'duration_s = "long"', r"'duration_s': expected float, got str"),
        ("goal_m = [5.0, 0.0]", "goal_m = [5.0]", r"robot.goal_m.*expected 2 items, got 1"),
        ("seed = 3", "seed = 1.5", r"'seed': expected int, got float"),
        ("duration_s = 10.0\n", "", r"'duration_s': missing, expected float"),
        ("start_m = [0.0, 0.0]\n", "", r"robot.start_m.*missing"),
        ("speed_mps = 1.0", "speed_mps = 1.0\nsped = 2.0", r"sped.*unknown key"),
        ("speed_mps = 1.0", "speed_mps = -1.0", r"speed_mps must be in \[0, 3\]"),
        ("duration_s = 10.0", "duration_s = 0.0", r"duration_s must be > 0"),
    ],
)
def test_mistakes_name_the_file_and_the_key(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_scenario(path)
    assert "scenario.toml" in str(err.value)


def test_unknown_scenario_lists_the_shipped_ones() -> None:
    with pytest.raises(ConfigError, match="not found.*head_on"):
        load_scenario("no_such_scenario")


def test_invalid_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(write(tmp_path, "name = "))
