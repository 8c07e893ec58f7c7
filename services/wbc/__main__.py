"""python -m services.wbc [--config services/wbc/config.toml] [--set walking.gait.step_width_m=0.3]"""

from __future__ import annotations

import sys

from services.wbc.config import DEFAULT_CONFIG, WbcConfig
from services.wbc.service import WbcService
from shared.service import run_service

if __name__ == "__main__":
    sys.exit(
        run_service(
            "wbc",
            "Whole-body walking controller (ALIP + QP) driven by each robot state",
            WbcConfig,
            DEFAULT_CONFIG,
            lambda bus, cfg, args: WbcService(bus, cfg, realtime=args.realtime),
        )
    )
