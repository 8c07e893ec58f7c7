"""python -m services.planner [--config services/planner/config.toml] [--set model_path="...nostl.pt"]"""

from __future__ import annotations

import sys

from services.planner.config import DEFAULT_CONFIG, PlannerServiceConfig
from services.planner.service import PlannerService
from shared.service import run_service

if __name__ == "__main__":
    sys.exit(
        run_service(
            "planner",
            "Social path planner (TorchScript CVAE with STL-trained locomotion limits)",
            PlannerServiceConfig,
            DEFAULT_CONFIG,
            lambda bus, cfg, args: PlannerService(bus, cfg),
        )
    )
