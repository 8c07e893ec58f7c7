"""Robot-pedestrian contact events, and who caused each one.

A *contact* with one person starts when the planar centre distance drops below ``contact_m``
(robot + pedestrian radius, shared/limits.toml: 0.55 m) and ends when it rises above
``contact_m + hysteresis_m`` (0.05 m), so a distance that jitters around the threshold is one
contact, not many. The distance is evaluated at the stamps of both tracks (people at the crowd
rate, 10 Hz; the robot's pose, 25 Hz), each track interpolated linearly; a gap of more than
``MAX_GAP_S`` in a person's track (the replay lost them) ends a contact. A graze that the sim's
1 kHz ``collisions`` count sees but the interpolated tracks do not (a closest pass within a few
cm of the threshold) is no contact here: the two counts are related, not equal, and the report
counts the episodes with a collision but no contact.

Who caused it: over the ``window_s`` (1 s) before the onset (the threshold crossing,
interpolated between samples; shorter if either track starts later) the distance closed,
d(start) - d(onset), is split into the robot's share, the integral of the robot velocity
projected on the unit vector robot -> person, and the person's share, the integral of minus the
person's velocity on that vector (their sum is the distance closed, to first order in the step).
The contact is **robot-caused** when the robot's share is larger than the person's and
positive, else **person-caused** (a person walking into a standing or retreating robot; a
contact present from the first sample, with no window, is person-caused too).

Replayed ETH/UCY people do not react to the robot, so a person-caused contact there says little
about the navigation; the robot-caused ones are the robot's fault.

Pure functions of the tracks as the episode monitor and ``trace.npz`` hold them: robot
``[t, x, y]`` rows, people ``[id, t, x, y]`` rows (or ``{id: [(t, x, y), ...]}``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

HYSTERESIS_M = 0.05
WINDOW_S = 1.0
MAX_GAP_S = 1.0  # a person's track silent this long: they left the replay
GRID_S = 0.02  # resampling step of the share integrals (finer than both tracks)
ROBOT, PERSON = "robot", "person"


@dataclasses.dataclass(frozen=True)
class Contact:
    ped_id: int
    t_start_s: float  # threshold crossing (interpolated)
    t_end_s: float  # first sample above threshold + hysteresis (or the track's last sample)
    min_distance_m: float
    window_s: float  # length of the pre-onset window actually used
    robot_share_m: float  # distance the robot closed in the window
    person_share_m: float  # distance the person closed in the window
    robot_speed_mps: float  # mean speed over the window
    person_speed_mps: float
    cause: str  # ROBOT | PERSON

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _person_tracks(people: np.ndarray | Mapping[int, Sequence]) -> dict[int, np.ndarray]:
    """``{id: [t, x, y] rows sorted by t}`` from either people layout."""
    if isinstance(people, Mapping):
        tracks = {int(k): np.asarray(v, dtype=float).reshape(-1, 3) for k, v in people.items()}
    else:
        arr = np.asarray(people, dtype=float).reshape(-1, 4)
        tracks = {int(pid): arr[arr[:, 0] == pid, 1:4] for pid in np.unique(arr[:, 0])}
    return {k: v[np.argsort(v[:, 0], kind="stable")] for k, v in tracks.items() if len(v)}


def _shares(robot: np.ndarray, seg: np.ndarray, t0: float, t1: float) -> tuple[float, float, float, float]:
    """(robot share, person share, robot mean speed, person mean speed) of the distance closed in [t0, t1]."""
    if t1 - t0 <= 1e-9:
        return 0.0, 0.0, 0.0, 0.0
    t = np.linspace(t0, t1, max(2, math.ceil((t1 - t0) / GRID_S) + 1))
    r = np.column_stack([np.interp(t, robot[:, 0], robot[:, 1]), np.interp(t, robot[:, 0], robot[:, 2])])
    p = np.column_stack([np.interp(t, seg[:, 0], seg[:, 1]), np.interp(t, seg[:, 0], seg[:, 2])])
    rel = 0.5 * (p[1:] + p[:-1]) - 0.5 * (r[1:] + r[:-1])  # robot -> person at each interval's middle
    u = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-9)
    dr, dp = np.diff(r, axis=0), np.diff(p, axis=0)
    span = t1 - t0
    return (
        float((dr * u).sum()),
        float(-(dp * u).sum()),
        float(np.linalg.norm(dr, axis=1).sum() / span),
        float(np.linalg.norm(dp, axis=1).sum() / span),
    )


def find_contacts(
    robot: np.ndarray,
    people: np.ndarray | Mapping[int, Sequence],
    contact_m: float,
    hysteresis_m: float = HYSTERESIS_M,
    window_s: float = WINDOW_S,
) -> list[Contact]:
    """Every contact event of the episode, in time order (module docstring: the rule)."""
    rob = np.asarray(robot, dtype=float).reshape(-1, 3)
    rob = rob[np.argsort(rob[:, 0], kind="stable")]
    if len(rob) < 2:
        return []
    out: list[Contact] = []
    for pid, track in _person_tracks(people).items():
        track = track[(track[:, 0] >= rob[0, 0]) & (track[:, 0] <= rob[-1, 0])]
        if not len(track):
            continue
        cuts = np.flatnonzero(np.diff(track[:, 0]) > MAX_GAP_S) + 1
        for seg in np.split(track, cuts):
            out.extend(_segment_contacts(pid, rob, seg, contact_m, hysteresis_m, window_s))
    return sorted(out, key=lambda c: (c.t_start_s, c.ped_id))


def _segment_contacts(
    pid: int, rob: np.ndarray, seg: np.ndarray, contact_m: float, hysteresis_m: float, window_s: float
) -> list[Contact]:
    # both tracks' stamps, each interpolated: a close pass between two crowd samples (0.1 s, ~15 cm
    # of relative motion) is still seen
    t = seg[:, 0]
    t = np.union1d(t, rob[(rob[:, 0] > t[0]) & (rob[:, 0] < t[-1]), 0])
    px, py = np.interp(t, seg[:, 0], seg[:, 1]), np.interp(t, seg[:, 0], seg[:, 2])
    d = np.hypot(px - np.interp(t, rob[:, 0], rob[:, 1]), py - np.interp(t, rob[:, 0], rob[:, 2]))
    events: list[tuple[float, int, int]] = []  # (onset time, first inside index, end index)
    start: tuple[float, int] | None = None
    for k in range(len(t)):
        if start is None and d[k] < contact_m:
            onset = t[k]
            if k > 0:  # d[k-1] >= contact_m > d[k]: interpolate the crossing
                onset = t[k - 1] + (d[k - 1] - contact_m) / (d[k - 1] - d[k]) * (t[k] - t[k - 1])
            start = (float(onset), k)
        elif start is not None and d[k] > contact_m + hysteresis_m:
            events.append((*start, k))
            start = None
    if start is not None:
        events.append((*start, len(t) - 1))  # still in contact where the track ends
    out = []
    for onset, k0, k1 in events:
        w0 = max(onset - window_s, float(t[0]), float(rob[0, 0]))
        r_share, p_share, r_speed, p_speed = _shares(rob, seg, w0, onset)
        out.append(
            Contact(
                ped_id=pid,
                t_start_s=onset,
                t_end_s=float(t[k1]),
                min_distance_m=float(d[k0 : k1 + 1].min()),
                window_s=onset - w0,
                robot_share_m=r_share,
                person_share_m=p_share,
                robot_speed_mps=r_speed,
                person_speed_mps=p_speed,
                cause=ROBOT if r_share > p_share and r_share > 0.0 else PERSON,
            )
        )
    return out


def contact_threshold_m() -> float:
    """Robot + pedestrian radius from shared/limits.toml (the collision threshold)."""
    from shared.limits import load_limits  # noqa: PLC0415 - keeps the classifier itself import-light

    lim = load_limits()
    return lim.robot_radius_m + lim.pedestrian_radius_m


def contact_fields(contacts: Sequence[Contact]) -> dict:
    """The EpisodeResult fields of a list of contacts (events as dicts, counts per cause)."""
    return {
        "contacts": [c.as_dict() for c in contacts],
        "contacts_robot_caused": sum(c.cause == ROBOT for c in contacts),
        "contacts_person_caused": sum(c.cause == PERSON for c in contacts),
    }


def rescore_row(row: dict, trace: Path, contact_m: float | None = None) -> dict:
    """``row`` with the contact fields, ``success_no_fault`` and ``mean_cmd_velocity_mps`` recomputed
    from the episode's ``trace.npz`` (runs made before these fields existed); unchanged without a trace."""
    if not trace.is_file():
        return dict(row)
    data = np.load(trace)
    contacts = find_contacts(data["robot"], data["people"], contact_threshold_m() if contact_m is None else contact_m)
    out = {**row, **contact_fields(contacts)}
    out["success_no_fault"] = no_fault_success(out)
    cmds = data["step_cmds"] if "step_cmds" in data.files else np.zeros((0, 3))
    if "mean_cmd_velocity_mps" not in row and len(cmds):
        out["mean_cmd_velocity_mps"] = float(np.mean(cmds[:, 1]))
    return out


def no_fault_success(row: Mapping) -> bool:
    """Goal reached (within the limit), no fall, no robot-caused contact."""
    return bool(row.get("goal_reached")) and not row.get("falls") and not row.get("contacts_robot_caused")
