"""Planner service configuration (``services/planner/config.toml``), loaded strictly by shared.config."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from services.planner.selection import SELECTION_RULES
from shared.config import POSITIVE, Range
from shared.msgs.bounds import MAX_SAMPLES

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = Path(__file__).with_name("config.toml")


@dataclasses.dataclass(frozen=True)
class PlannerServiceConfig:
    RANGES = {
        # + the mode decode and 2 arrival candidates must fit one Path message (shared/msgs/bounds.py)
        "num_samples": Range(ge=1, le=MAX_SAMPLES - 3),
        "seed": Range(ge=0),  # numpy's default_rng needs >= 0
        "max_neighbours": Range(ge=0),  # 0 = plan as if alone
        "pose_timeout_s": POSITIVE,
        "crowd_timeout_s": POSITIVE,
        "forget_person_after_s": POSITIVE,
    }
    model_path: str = "services/planner/models/zara1_stl.pt"
    num_samples: int = 20
    seed: int = 0
    max_neighbours: int = 64
    pose_timeout_s: float = 0.5
    crowd_timeout_s: float = 0.5
    forget_person_after_s: float = 1.2
    #: which sample the MPC gets (services/planner/selection.py); "mode" had the lowest deployed ADE
    #: on the val part of every split, for every planner (offline/planner/results/results.md)
    selection: str = "mode"

    def validate(self) -> None:
        if self.selection not in SELECTION_RULES:
            raise ValueError(f"selection: must be one of {', '.join(SELECTION_RULES)}, got {self.selection!r}")

    def resolved_model(self) -> Path:
        p = Path(self.model_path)
        return p if p.is_absolute() else REPO / p
