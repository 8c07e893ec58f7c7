"""MPC bound arms (Remark 1): the overrides reach the MPC's command line and its real config."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from services.mpc.config import load_mpc_config
from services.mpc.core import MpcCore
from shared.config import ConfigError
from shared.limits import load_limits
from shared.service import overrides_from
from tools.demo.episode import EpisodeSpec, build_launch
from tools.evaluate import __main__ as evaluate
from tools.evaluate.arms import CONSERVATIVE, RELAXED, WALKABLE, arm_config, arm_overrides, describe, parse_arms


def service_args(spec: EpisodeSpec) -> dict[str, list[str]]:
    launch = build_launch(spec, 7447, Path("/tmp/unused"), (8.0, 0.0), 0.3)
    return {s.name: list(s.args) for s in launch.service}


def sets(args: list[str]) -> list[str]:
    return [args[i + 1] for i, a in enumerate(args) if a == "--set"]


def test_relaxed_arm_puts_its_sets_on_the_mpc_and_the_config_takes_them() -> None:
    base = service_args(EpisodeSpec(mode="lockstep"))
    relaxed = service_args(EpisodeSpec(mode="lockstep", overrides=arm_overrides(RELAXED)))
    assert sets(relaxed["mpc"]) == [
        "service.yield_when_infeasible=true",  # stack.toml's own, kept
        "service.max_touchdown_speed_mps=1.4",
        "service.max_reference_speed_mps=1.2",
    ]
    assert {k: v for k, v in relaxed.items() if k != "mpc"} == {k: v for k, v in base.items() if k != "mpc"}
    # the substitution episodes replace the MPC's args: the arm's sets still come last
    ds = service_args(EpisodeSpec(mode="lockstep", dataset="x.txt", overrides=arm_overrides(RELAXED)))
    assert sets(ds["mpc"])[0] == "service.yield_when_infeasible=false" and len(sets(ds["mpc"])) == 3

    # the real services/mpc config, loaded as the service does from those --set args
    cfg = load_mpc_config(overrides=overrides_from(sets(relaxed["mpc"])))
    assert cfg.service.max_touchdown_speed_mps == 1.4 and cfg.service.max_reference_speed_mps == 1.2
    limits = load_limits()
    assert MpcCore(limits, cfg).limits.v_sag_max_mps == pytest.approx(limits.v_sag_max_mps)
    assert dataclasses.replace(cfg.service, yield_when_infeasible=False) == arm_config(RELAXED).service
    shipped = arm_config(CONSERVATIVE)
    assert arm_overrides(CONSERVATIVE) == () and shipped == load_mpc_config()
    assert MpcCore(limits, shipped).limits.v_sag_max_mps == pytest.approx(shipped.service.max_touchdown_speed_mps)


def test_bad_arms_and_overrides_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert parse_arms("conservative, relaxed,relaxed") == [CONSERVATIVE, RELAXED]
    with pytest.raises(ValueError, match="unknown MPC bound arm"):
        parse_arms("loose")
    assert evaluate.main(["--mpc-bounds", "loose", "--scenarios", "head_on"]) == 2
    assert "unknown MPC bound arm" in capsys.readouterr().err
    with pytest.raises(ValueError, match="overrides"):
        build_launch(EpisodeSpec(overrides=(("mcp", "a=1"),)), 7447, Path("/x"), (0, 0), 0.3)
    # the MPC's own validation still applies to what an arm would set
    with pytest.raises(ConfigError, match="min_reference_speed_mps: must be <="):
        load_mpc_config(overrides=overrides_from(["service.max_reference_speed_mps=0.2"]))


def test_walkable_arm_adds_the_turn_envelope_to_the_relaxed_one() -> None:
    walkable = service_args(EpisodeSpec(mode="lockstep", dataset="x.txt", overrides=arm_overrides(WALKABLE)))
    assert sets(walkable["mpc"])[1:] == [*(kv for _, kv in arm_overrides(RELAXED)), "service.model_turn_envelope=true"]
    cfg = arm_config(WALKABLE)
    assert cfg.service.model_turn_envelope and not arm_config(RELAXED).service.model_turn_envelope
    assert "turn envelope" in describe(WALKABLE) and "flat 15 deg" in describe(RELAXED)
    assert parse_arms("conservative,relaxed,walkable") == [CONSERVATIVE, RELAXED, WALKABLE]
