"""MPC settings: a nonsense value is a config error that names its key."""

from __future__ import annotations

import pytest

from services.mpc.config import MpcConfig
from shared.config import ConfigError, from_dict


@pytest.mark.parametrize(
    "table, key",
    [
        ({"service": {"replan_rate_hz": 0.0}}, "service.replan_rate_hz"),
        ({"service": {"path_timeout_s": -1.0}}, "service.path_timeout_s"),
        ({"barrier": {"range_m": 0.0}}, "barrier.range_m"),
        ({"barrier": {"margin_m": -0.1}}, "barrier.margin_m"),
    ],
)
def test_mpc_settings_errors_name_the_key(table: dict, key: str):
    with pytest.raises(ConfigError, match=rf"{key}'?: expected"):
        from_dict(table, MpcConfig, "test")
