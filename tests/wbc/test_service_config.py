"""WBC service settings: nonsense values are config errors naming the key, never a traceback later."""

from __future__ import annotations

import subprocess
import sys

import pytest

from services.wbc.config import WbcConfig
from shared.config import ConfigError, from_dict


@pytest.mark.parametrize(
    "key, value",
    [
        ("gait_status_rate_hz", 0.0),  # divided by at start-up
        ("gait_status_rate_hz", float("nan")),
        ("budget_us", -5.0),
        ("step_command_timeout_s", 0.0),
        ("max_state_age_s", -1.0),
        ("rt_stand_after_s", float("inf")),
    ],
)
def test_nonsense_service_settings_are_rejected(key: str, value: float):
    with pytest.raises(ConfigError, match=rf"service\.{key}'?: expected (a finite|> 0|>= 0)"):
        from_dict({"service": {key: value}}, WbcConfig, "test")


def test_defaults_and_zero_where_zero_means_off_are_accepted():
    from_dict({}, WbcConfig, "test")
    from_dict({"service": {"max_state_age_s": 0.0, "stop_forward_min_mps": 0.0}}, WbcConfig, "test")


def test_cli_names_the_set_override_and_exits_2():
    out = subprocess.run(
        [sys.executable, "-m", "services.wbc", "--set", "service.gait_status_rate_hz=0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out
    assert "--set service.gait_status_rate_hz: expected > 0, got 0" in out.stderr  # names --set, not the file
    assert "Traceback" not in out.stderr
