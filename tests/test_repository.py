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
