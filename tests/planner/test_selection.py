"""The selection rules on hand-made candidates, and the planner config that names one."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.config import DEFAULT_CONFIG, PlannerServiceConfig
from services.planner.selection import SELECTION_RULES, arrival_candidates, crowd_clearance, select
from shared.config import ConfigError, load_dataclass
from shared.limits import load_limits

T = 8


def straight(dx: float, dy: float) -> np.ndarray:
    """A path walking (dx, dy) per step from the origin."""
    k = np.arange(1, T + 1)[:, None]
    return k * np.array([dx, dy])


def pick(rule: str, paths: list[np.ndarray], violation=None, goal=(3.0, 0.0), **kw) -> int:
    p = np.stack(paths)[None]
    v = np.zeros((1, len(paths))) if violation is None else np.asarray(violation, dtype=float)[None]
    return int(select(rule, p, v, np.asarray(goal, dtype=float)[None], **kw)[0])


FAN = [straight(0.4, dy) for dy in (-0.1, -0.05, 0.0, 0.05, 0.1)]  # medoid: the middle one


@pytest.mark.parametrize("rule", [r for r in SELECTION_RULES if r != "crowd"])
def test_no_rule_trades_a_spec_for_anything(rule: str) -> None:
    # the violating candidate is the goal-closest, the centre and the mode: still never chosen
    paths = [*FAN, straight(0.4, 0.0)]
    violation = [0, 0, 0.5, 0, 0, 0]
    is_mode = np.zeros((1, 6), dtype=bool)
    is_mode[0, 2] = True
    assert pick(rule, paths, violation, is_mode=is_mode) != 2


def test_goal_rule_takes_the_endpoint_nearest_the_goal() -> None:
    assert pick("goal", FAN, goal=(3.2, 0.8)) == 4


def test_medoid_takes_the_centre_of_the_cloud() -> None:
    assert pick("medoid", FAN) == 2


def test_density_takes_the_centre_of_the_bigger_cluster() -> None:
    left = [straight(0.4, dy) for dy in (0.30, 0.32, 0.34)]
    right = [straight(0.4, dy) for dy in (-0.30, -0.34)]
    # the medoid of all five lies in the bigger cluster too, but density ignores the far one
    assert pick("density", right + left) == 3
    outlier = [straight(0.4, 2.0)] * 4  # four copies far away: the medoid is pulled, density is not
    assert pick("density", left + outlier[:1]) == 1


def test_mode_rule_prefers_the_mode_path_else_the_medoid() -> None:
    is_mode = np.zeros((1, 5), dtype=bool)
    is_mode[0, 4] = True
    assert pick("mode", FAN, is_mode=is_mode) == 4
    assert pick("mode", FAN, [0, 0, 0, 0, 0.2], is_mode=is_mode) == 1  # mode violates: medoid of the rest
    assert pick("mode", FAN) == 2  # no mode path given: the medoid


def test_crowd_rule_keeps_clear_of_predicted_people() -> None:
    # a person ahead on the straight line, walking toward the robot
    now = np.array([[[2.4, 0.0]]])
    vel = np.array([[[-0.2, 0.0]]])
    paths = np.stack([straight(0.4, 0.0), straight(0.4, 0.15), straight(0.4, -0.2)])[None]
    clearance = crowd_clearance(paths, now, vel, np.ones((1, 1)))
    assert clearance[0, 0] < 0.1 < 0.55 < clearance[0, 2]
    index = select("crowd", paths, np.zeros((1, 3)), np.array([[3.0, 0.0]]), clearance=clearance)
    assert index[0] in (1, 2) and clearance[0, index[0]] >= 0.55
    # nobody around: clearance is infinite and the rule is the medoid
    alone = crowd_clearance(paths, np.zeros((1, 0, 2)), np.zeros((1, 0, 2)), np.zeros((1, 0)))
    assert np.isinf(alone).all()


def test_dropped_candidates_are_never_chosen() -> None:
    valid = np.array([[True, True, False, True, True]])
    assert pick("medoid", FAN, valid=valid) != 2
    assert pick("goal", FAN, goal=(3.2, 0.0), valid=valid) != 2


def test_arrival_candidates_only_near_the_goal() -> None:
    lim = load_limits()
    reach = lim.v_sag_max_mps * lim.step_time_s
    paths, valid = arrival_candidates(np.array([[0.5 * reach, 0.0], [2.0 * reach, 0.0]]), lim, T)
    assert paths.shape == (2, 2, T, 2) and valid.tolist() == [[True, True], [False, False]]
    np.testing.assert_allclose(paths[0, 0, -1], [0.5 * reach, 0.0])
    np.testing.assert_allclose(paths[0, 1], 0.0)


def test_unknown_rule_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="unknown selection rule 'nearest'"):
        pick("nearest", FAN)
    with pytest.raises(ConfigError, match="selection"):
        load_dataclass(DEFAULT_CONFIG, PlannerServiceConfig, overrides={"selection": "nearest"})
    assert load_dataclass(DEFAULT_CONFIG, PlannerServiceConfig).selection == "mode"
