"""The repository carries its own documentation and no machine's layout.

Every tracked file, the binary planner models included, is searched for absolute paths of the
usual machine roots, for this checkout's own absolute path, and for citations of design notes
that live outside the repository (docs/ holds this project's own).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
MACHINE_ROOTS = re.compile(rb"(?<![\w.])/(?:work|root|home|Users|opt|mnt|srv)/[\w.-]+")
# written so that this file does not match itself: [.] and [t] match what they enclose
OUTSIDE_DOCS = re.compile(rb"shared/(?:desig[n]|referenc[e])/|FACTS[.]md")


def tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [REPO / p for p in out.decode().split("\0") if p and (REPO / p).is_file()]


def test_no_tracked_file_holds_a_machine_path_or_cites_notes_outside_the_repository() -> None:
    own = str(REPO).encode()
    offenders = []
    for path in tracked_files():
        data = path.read_bytes()
        for pattern in (MACHINE_ROOTS, OUTSIDE_DOCS):
            m = pattern.search(data)
            if m:
                offenders.append(f"{path.relative_to(REPO)}: {m.group(0).decode(errors='replace')}")
        if own in data:
            offenders.append(f"{path.relative_to(REPO)}: this checkout's absolute path")
    assert not offenders, "\n".join(offenders)


def test_every_doc_the_code_cites_exists() -> None:
    cited = re.compile(rb"docs/([A-Z_]+\.md)")
    missing = set()
    for path in tracked_files():
        for name in cited.findall(path.read_bytes()):
            if not (REPO / "docs" / name.decode()).is_file():
                missing.add(f"{path.relative_to(REPO)} -> docs/{name.decode()}")
    assert not missing, sorted(missing)


def _readme_process_rows() -> dict[str, tuple[str, set[str], set[str]]]:
    """README "What runs": name -> (rate, input keys, output keys), transport families left out."""
    text = (REPO / "README.md").read_text()
    section = text[text.index("## What runs") :]
    section = section[: section.index("\n## ", 4)]
    rows = {}
    generic = ("events/", "diag/", "health/", "batch/", "link/")
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 5 or not cells[1].startswith("`services."):
            continue

        def keys(cell: str) -> set[str]:
            return {k for k in re.findall(r"`([a-z_/*<>.]+)`", cell) if not k.startswith(generic)}

        rows[cells[0]] = (cells[2], keys(cells[3]), keys(cells[4]))
    return rows


def test_readme_process_table_matches_the_declared_ports() -> None:
    from services.goal.__main__ import GoalService
    from services.mpc.service import MpcService
    from services.planner.service import PlannerService
    from services.sim.service import SimService
    from services.viz.__main__ import VizService
    from services.wbc.service import WbcService

    rows = _readme_process_rows()
    for cls in (SimService, WbcService, MpcService, PlannerService, GoalService, VizService):
        assert cls.name in rows, f"README 'What runs' has no row for {cls.name}"
        rate, inputs, outputs = rows[cls.name]
        p = cls.ports
        assert rate == p.rate, (cls.name, rate, p.rate)
        assert inputs == p.input_keys(), (cls.name, inputs, p.input_keys())
        assert outputs == p.output_keys(), (cls.name, outputs, p.output_keys())


def test_every_service_of_the_launch_file_is_a_declared_service_package() -> None:
    import tomllib

    spec = tomllib.loads((REPO / "tools/demo/stack.toml").read_text())
    rows = _readme_process_rows()
    for svc in spec["service"]:
        module = svc["module"]
        assert module.startswith("services.") and (REPO / module.replace(".", "/") / "__main__.py").is_file(), module
        assert svc["name"] in rows, f"{svc['name']} is launched but not in README 'What runs'"
