"""Config files with wrong types, missing and unknown keys, garbage: always a one-line
ConfigError naming the file (and the key), never another exception."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shared.config import ConfigError, load_dataclass
from tests.fuzz import toml_text

REPO = Path(__file__).resolve().parents[2]
PathT = tuple[str | int, ...]


def targets() -> list[tuple[str, type, Path]]:
    from services.mpc.config import MpcConfig
    from services.planner.config import PlannerServiceConfig
    from services.recorder.config import RecorderConfig
    from services.sim.config import SimConfig
    from services.wbc.config import WbcConfig
    from tools.launch.spec import LaunchSpec

    return [
        ("SimConfig", SimConfig, REPO / "services/sim/config.toml"),
        ("WbcConfig", WbcConfig, REPO / "services/wbc/config.toml"),
        ("MpcConfig", MpcConfig, REPO / "services/mpc/config.toml"),
        ("PlannerServiceConfig", PlannerServiceConfig, REPO / "services/planner/config.toml"),
        ("RecorderConfig", RecorderConfig, REPO / "services/recorder/config.toml"),
        ("LaunchSpec", LaunchSpec, REPO / "tools/demo/stack.toml"),
    ]


TARGETS = targets()
EXAMPLES = 120

scalars = (
    st.booleans()
    | st.integers()
    | st.integers(min_value=1 << 63, max_value=1 << 70)
    | st.floats()
    | st.text(max_size=10)
    | st.dates()
    | st.datetimes()
)
toml_values = st.recursive(
    scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)  # fmt: skip


def paths(tree: Any, prefix: PathT = ()) -> list[PathT]:
    out: list[PathT] = []
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out.extend(paths(v, (*prefix, k)))
    return out


def dotted(path: PathT) -> str:
    text = ""
    for p in path:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else p)
    return text


def parent(tree: Any, path: PathT) -> Any:
    for p in path[:-1]:
        tree = tree[p]
    return tree


@st.composite
def mutated(draw: st.DrawFn, base: dict[str, Any]) -> tuple[str, str | bytes, str | None]:
    """(kind, file content, key the error must name or None)."""
    tree = copy.deepcopy(base)
    kind = draw(st.sampled_from(["delete", "unknown", "retype", "garbage", "bytes", "empty"]))
    all_paths = paths(tree)
    if kind == "delete":
        path = draw(st.sampled_from(all_paths))
        owner = parent(tree, path)
        del owner[path[-1]]
        return kind, toml_text.dumps(tree), None  # a default may cover it: named only if missing
    if kind == "unknown":
        tables = [()] + [p for p in all_paths if isinstance(parent(tree, (*p, "x")), dict)]  # dict nodes
        where = draw(st.sampled_from(tables))
        name = "zz_unknown_" + draw(st.from_regex(r"[a-z0-9_]{1,6}", fullmatch=True))
        parent(tree, (*where, name))[name] = draw(toml_values)
        return kind, toml_text.dumps(tree), dotted((*where, name))
    if kind == "retype":
        path = draw(st.sampled_from(all_paths))
        parent(tree, path)[path[-1]] = draw(toml_values)
        return kind, toml_text.dumps(tree), None
    if kind == "garbage":
        return kind, draw(st.text(max_size=200)), None
    if kind == "bytes":
        return kind, draw(st.binary(max_size=200)), None
    return kind, "", None


def check_one(cls: type, path: Path, kind: str, must_name: str | None) -> None:
    try:
        obj = load_dataclass(path, cls)
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg, f"{kind}: multi-line error {msg!r}"
        assert str(path) in msg, f"{kind}: error does not name the file: {msg!r}"
        if must_name is not None:
            assert f"'{must_name}'" in msg, f"{kind}: error does not name key {must_name!r}: {msg!r}"
        if "missing" in msg:
            assert "key '" in msg, msg
        return
    assert dataclasses.is_dataclass(obj) and isinstance(obj, cls), f"{kind}: returned {obj!r}"
    assert must_name is None, f"{kind}: unknown key {must_name!r} accepted"


@pytest.mark.parametrize(("name", "cls", "base_file"), TARGETS, ids=[t[0] for t in TARGETS])
def test_config_mutations_give_one_line_config_errors(name: str, cls: type, base_file: Path, tmp_path: Path) -> None:
    base = tomllib.loads(base_file.read_text())
    load_dataclass(base_file, cls)  # the shipped file itself is valid
    target = tmp_path / f"{name}.toml"

    @settings(max_examples=EXAMPLES, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(mutated(base))
    def run(case: tuple[str, str | bytes, str | None]) -> None:
        kind, content, must_name = case
        if isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content)
        check_one(cls, target, kind, must_name)

    run()


def test_missing_and_unreadable_files_are_config_errors(tmp_path: Path) -> None:
    _, cls, _ = TARGETS[0]
    for path in (tmp_path / "nope.toml", tmp_path):
        with pytest.raises(ConfigError, match=str(path.name)):
            load_dataclass(path, cls)
