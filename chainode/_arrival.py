"""Interim arrival times from recorded samples (internal).

A bead's arrival is the first time its ``|displacement|`` reaches a level, linearly
interpolated between the two output samples around the crossing. This is a sample-based
stand-in used by the collapse metrics (:mod:`chainode.similarity`) and the global error
estimate (:mod:`chainode.verify`) until event-located arrival times are available; its
resolution is a fraction of the output spacing, which both document.
"""

from __future__ import annotations

import numpy as np

__all__ = ["crossing_times", "ARRIVAL_FRACTION"]

#: Default arrival level, as a fraction of a bead's largest |displacement|.
ARRIVAL_FRACTION = 0.01


def crossing_times(t: np.ndarray, X: np.ndarray, level: np.ndarray | float) -> np.ndarray:
    """First time each column of ``|X|`` reaches ``level`` (per column), interpolated.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    X : ndarray, shape (n, m)
        Samples; NaN rows (past a failure) never cross.
    level : float or ndarray, shape (m,)
        Crossing level per column (> 0; a column with a level that is not positive
        and finite gets NaN).

    Returns
    -------
    ndarray, shape (m,)
        Crossing times (s); NaN where the column never reaches its level.
    """
    A = np.abs(np.asarray(X, dtype=float))
    t = np.asarray(t, dtype=float)
    lev = np.broadcast_to(np.asarray(level, dtype=float), (A.shape[1],))
    out = np.full(A.shape[1], np.nan)
    with np.errstate(invalid="ignore"):
        hit = A >= lev[None, :]
    for c in range(A.shape[1]):
        if not (np.isfinite(lev[c]) and lev[c] > 0):
            continue
        idx = np.flatnonzero(hit[:, c])
        if idx.size == 0:
            continue
        j = int(idx[0])
        if j == 0:
            out[c] = t[0]
            continue
        a0, a1 = A[j - 1, c], A[j, c]
        w = (lev[c] - a0) / (a1 - a0) if a1 > a0 else 1.0
        out[c] = t[j - 1] + w * (t[j] - t[j - 1])
    return out
