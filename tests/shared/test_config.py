"""Strict TOML config loading: every bad input names file, key and expected type."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from shared.config import POSITIVE, ConfigError, Range, load_dataclass, ranges_missing
from shared.limits import load_limits


@dataclasses.dataclass(frozen=True)
class LoopCfg:
    rate_hz: float
    realtime: bool = False


@dataclasses.dataclass(frozen=True)
class Cfg:
    name: str
    loop: LoopCfg
    gains: list[float] = dataclasses.field(default_factory=list)

    def validate(self) -> None:
        if self.loop.rate_hz <= 0:
            raise ValueError("key 'loop.rate_hz': must be > 0")


def write(tmp_path, text):
    p = tmp_path / "svc.toml"
    p.write_text(text)
    return p


def test_valid_config_with_defaults_and_int_for_float(tmp_path):
    cfg = load_dataclass(write(tmp_path, 'name = "sim"\n[loop]\nrate_hz = 1000\n'), Cfg)
    assert cfg.loop.rate_hz == 1000.0 and isinstance(cfg.loop.rate_hz, float)
    assert cfg.loop.realtime is False and cfg.gains == []


@pytest.mark.parametrize(
    "text, message",
    [
        ('name = "x"\n[loop]\nrate_hz = "fast"\n', "key 'loop.rate_hz': expected float, got str ('fast')"),
        ('name = "x"\n[loop]\n', "key 'loop.rate_hz': missing, expected float"),
        ('name = "x"\n[loop]\nrate_hz = 1\nrate = 2\n', "key 'loop.rate': unknown key"),
        ("name = 3\n[loop]\nrate_hz = 1\n", "key 'name': expected str, got int"),
        ('name = "x"\ngains = [1, "a"]\n[loop]\nrate_hz = 1\n', "key 'gains[1]': expected float"),
        ('name = "x"\n[loop]\nrate_hz = 1\nrealtime = 1\n', "key 'loop.realtime': expected bool, got int"),
        ('name = "x"\n[loop]\nrate_hz = -1\n', "key 'loop.rate_hz': must be > 0"),
        ('name = "x\n', "invalid TOML"),
    ],
)
def test_bad_config_names_file_key_and_type(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_dataclass(path, Cfg)
    assert str(path) in str(err.value)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_dataclass(tmp_path / "nope.toml", Cfg)


def test_overrides_win_and_are_validated(tmp_path):
    path = write(tmp_path, 'name = "x"\n[loop]\nrate_hz = 1\n')
    assert load_dataclass(path, Cfg, {"loop": {"rate_hz": 5}}).loop.rate_hz == 5.0
    with pytest.raises(ConfigError, match="loop.rate_hz"):
        load_dataclass(path, Cfg, {"loop": {"rate_hz": "x"}})


def test_shipped_limits_load():
    lim = load_limits()
    assert lim.step_time_s == pytest.approx(0.4)
    assert lim.v_sag_min_mps < lim.v_sag_max_mps
    assert 0 < lim.dtheta_max_rad < 0.5


@dataclasses.dataclass(frozen=True)
class _Ranged:
    RANGES = {"rate_hz": POSITIVE, "count": Range(ge=1), "gains": Range(ge=0, le=10)}
    rate_hz: float = 10.0
    count: int = 3
    gains: tuple[float, ...] = (1.0, 2.0)


def test_out_of_range_values_name_the_key_and_the_expected_range(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("rate_hz = 0\n")
    with pytest.raises(ConfigError, match=r"c.toml: key 'rate_hz': expected > 0, got 0.0$"):
        load_dataclass(p, _Ranged)
    p.write_text("gains = [1.0, 11.0]\n")
    with pytest.raises(ConfigError, match=r"key 'gains\[1\]': expected >= 0 and <= 10, got 11.0"):
        load_dataclass(p, _Ranged)


def test_a_bad_set_value_names_set_not_the_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("rate_hz = 5.0\n")
    with pytest.raises(ConfigError) as err:
        load_dataclass(p, _Ranged, {"count": -3})
    assert str(err.value) == "--set count: expected >= 1, got -3"
    with pytest.raises(ConfigError, match=r"^--set rate_hz: expected float, got str"):
        load_dataclass(p, _Ranged, {"rate_hz": "fast"})


SERVICE_CONFIGS = [
    ("services.wbc.config", "WbcConfig"),
    ("services.mpc.config", "MpcConfig"),
    ("services.sim.config", "SimConfig"),
    ("services.planner.config", "PlannerServiceConfig"),
    ("services.recorder.config", "RecorderConfig"),
    ("services.example.__main__", "ExampleConfig"),
]


@pytest.mark.parametrize(("module", "name"), SERVICE_CONFIGS)
def test_every_numeric_service_setting_has_a_declared_range(module, name):
    import importlib

    cls = getattr(importlib.import_module(module), name)
    assert ranges_missing(cls) == []


REPO = Path(__file__).resolve().parents[2]
SHIPPED_TOML = {
    "services.wbc.config": "services/wbc/config.toml",
    "services.mpc.config": "services/mpc/config.toml",
    "services.sim.config": "services/sim/config.toml",
    "services.planner.config": "services/planner/config.toml",
    "services.recorder.config": "services/recorder/config.toml",
    "services.example.__main__": "services/example/config.toml",
}


def _out_of_range(obj: object, prefix: str = "") -> tuple[list[str], int]:
    """(dotted keys of ``obj``'s tree whose value is outside its RANGES entry, entries checked)."""
    bad: list[str] = []
    checked = 0
    ranges: dict[str, Range] = getattr(type(obj), "RANGES", {})
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        value, key = getattr(obj, f.name), f"{prefix}{f.name}"
        items = value if isinstance(value, (list, tuple)) else (value,)
        for i, v in enumerate(items):
            if dataclasses.is_dataclass(v):
                sub_bad, sub_checked = _out_of_range(v, f"{key}[{i}]." if items is value else f"{key}.")
                bad += sub_bad
                checked += sub_checked
        if f.name in ranges:
            checked += 1
            bad += [f"{key}={v!r}" for v in items if v is not None and not ranges[f.name].contains(v)]
    return bad, checked


@pytest.mark.parametrize(("module", "name"), SERVICE_CONFIGS)
def test_defaults_and_shipped_configs_satisfy_their_ranges(module, name):
    import importlib

    cls = getattr(importlib.import_module(module), name)
    shipped = load_dataclass(REPO / SHIPPED_TOML[module], cls)  # the loader checks every range
    for cfg in (cls(), shipped):  # defaults are never range-checked by the loader: walk them here
        bad, checked = _out_of_range(cfg)
        assert bad == [], f"{name}: out of range: {bad}"
        assert checked > 0


WBC = ("services.wbc.config", "WbcConfig")
PLANNER = ("services.planner.config", "PlannerServiceConfig")


@pytest.mark.parametrize(
    ("target", "overrides", "message"),
    [
        (WBC, {"service": {"gait_status_rate_hz": 0}}, "--set service.gait_status_rate_hz: expected > 0"),
        (WBC, {"service": {"budget_us": -5}}, "--set service.budget_us: expected > 0"),
        (WBC, {"service": {"max_state_age_s": -1}}, "--set service.max_state_age_s: expected >= 0"),
        (PLANNER, {"num_samples": -3}, "--set num_samples: expected >= 1"),
    ],
)
def test_known_bad_settings_are_one_line_errors(target, overrides, message):
    import importlib

    module, name = target
    cls = getattr(importlib.import_module(module), name)
    with pytest.raises(ConfigError) as err:
        load_dataclass(REPO / SHIPPED_TOML[module], cls, overrides)
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)
