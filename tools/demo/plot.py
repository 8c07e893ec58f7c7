"""Episode plot: robot and pedestrian paths, planned paths, footsteps (PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_episode(monitor, goal: tuple[float, float], path: Path, title: str) -> Path:
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.6, 1]})
    for track in monitor.people.values():
        a = np.asarray(track)
        if len(a):
            ax.plot(a[:, 1], a[:, 2], color="tab:orange", lw=1, alpha=0.7)
            ax.plot(a[-1, 1], a[-1, 2], "o", color="tab:orange", ms=4)
    for _, p in monitor.paths[::3]:
        ax.plot(p[:, 0], p[:, 1], color="tab:green", lw=0.6, alpha=0.35)
    if monitor.robot_xy:
        r = np.asarray(monitor.robot_xy)
        ax.plot(r[:, 1], r[:, 2], color="tab:blue", lw=2, label="robot (pelvis)")
    if monitor.footsteps:
        f = np.asarray(monitor.footsteps)
        ax.plot(f[:, 1], f[:, 2], "s", color="navy", ms=3, label="footsteps")
    ax.plot(*goal, "*", color="red", ms=14, label="goal")
    ax.plot([], [], color="tab:orange", label="pedestrians")
    ax.plot([], [], color="tab:green", label="planned paths")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    if monitor.step_cmds:
        s = np.asarray(monitor.step_cmds)
        ax2.plot(s[:, 0], s[:, 1], label="commanded velocity (m/s)")
        ax2.plot(s[:, 0], np.degrees(s[:, 2]), label="commanded heading change (deg)")
    if monitor.com_speed:
        c = np.asarray(monitor.com_speed)
        ax2.plot(c[:, 0], c[:, 1], lw=0.8, alpha=0.7, label="CoM speed (m/s)")
    ax2.set_xlabel("simulation time (s)")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
