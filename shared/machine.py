"""The machine facts a results file states: measured when the experiment ran, not remembered.

Figures from a 2-vCPU cloud host change with its cores, its neighbours and its load, so every
results file and benchmark prints these beside its numbers.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
from pathlib import Path

#: the packages whose versions change what an episode computes
PACKAGES = ("torch", "mujoco", "pin", "piqp", "eclipse-zenoh", "mcap", "numpy", "protobuf")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _memory_gib() -> float:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    return float("nan")


def machine_facts() -> dict:
    """CPU model and count, memory, kernel, Python, load average now, package versions."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "-"
    one, five, fifteen = os.getloadavg()
    return {
        "cpu": _cpu_model(),
        "cpus": os.cpu_count() or 0,
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 0,
        "memory_gib": _memory_gib(),
        "kernel": platform.release(),
        "python": platform.python_version(),
        "load_average": [round(one, 2), round(five, 2), round(fifteen, 2)],
        "packages": versions,
    }


def facts_line(f: dict | None = None) -> str:
    """One line for a results file or a benchmark's header."""
    f = f or machine_facts()
    pk = ", ".join(f"{k} {v}" for k, v in f["packages"].items())
    la = " ".join(f"{x:.2f}" for x in f["load_average"])
    return (
        f"{f['cpu']}, {f['cpus']} CPUs ({f['cpus_usable']} usable), {f['memory_gib']} GiB, "
        f"Linux {f['kernel']}, Python {f['python']}, load average {la}; {pk}"
    )
