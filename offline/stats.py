"""Bootstrap confidence intervals for every evaluation table (planner, scenarios, substitution).

One function for means and rates (a rate is the mean of 0/1 outcomes). ``groups`` turns it into a
cluster bootstrap: whole groups are resampled, for samples that are not independent (the
overlapping windows of one pedestrian's track; the two planners' episodes of one person).

A percentile bootstrap of an outcome that never (or always) happened is the single point [0, 0]
(or [1, 1]); :func:`fmt_ci` then adds the rule-of-three bound (3/n), the 95 % upper bound of a rate
seen 0 times in n, so a table never suggests certainty that n episodes cannot give.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

N_BOOT = 2000
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    value: float  # the statistic on the data itself
    lo: float
    hi: float
    n: int  # samples (not groups)

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "lo": self.lo, "hi": self.hi, "n": self.n}


def bootstrap_mean(
    values: Sequence[float] | np.ndarray,
    groups: Sequence[object] | np.ndarray | None = None,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = 0,
) -> Estimate:
    """Mean and its percentile-bootstrap interval; NaN/None values are left out, empty -> NaN."""
    v = np.asarray([np.nan if x is None else x for x in values], dtype=np.float64)
    ok = np.isfinite(v)
    v = v[ok]
    if v.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    rng = np.random.default_rng(seed)
    if groups is None:
        idx = rng.integers(0, v.size, size=(n_boot, v.size))
        boots = v[idx].mean(axis=1)
    else:
        g = np.asarray(groups, dtype=object)[ok]
        _, gid = np.unique(g.astype(str), return_inverse=True)
        sums = np.bincount(gid, weights=v)
        counts = np.bincount(gid).astype(np.float64)
        pick = rng.integers(0, sums.size, size=(n_boot, sums.size))
        boots = sums[pick].sum(axis=1) / counts[pick].sum(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(boots, [a, 1.0 - a])
    return Estimate(float(v.mean()), float(lo), float(hi), int(v.size))


def bootstrap_rate(
    outcomes: Sequence[bool] | np.ndarray,
    groups: Sequence[object] | np.ndarray | None = None,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = 0,
) -> Estimate:
    """Share of true outcomes with its bootstrap interval."""
    return bootstrap_mean(np.asarray(outcomes, dtype=np.float64), groups, n_boot, level, seed)


def fmt_ci(e: Estimate, scale: float = 1.0, digits: int = 2, rate: bool = False) -> str:
    """``value [lo, hi]``; a rate seen never / always also gets the rule-of-three bound."""
    if e.n == 0 or not math.isfinite(e.value):
        return "-"
    s = f"{e.value * scale:.{digits}f} [{e.lo * scale:.{digits}f}, {e.hi * scale:.{digits}f}]"
    if rate and e.lo == e.hi:
        bound = min(1.0, 3.0 / e.n)
        s += f" (<= {bound * scale:.{digits}f})" if e.value == 0 else f" (>= {(1 - bound) * scale:.{digits}f})"
    return s
