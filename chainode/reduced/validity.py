"""Validity maps of the reduced models: their error against the full model over the parameter that controls it.

- :func:`bca_validity`: the binary-collision approximation on tapered chains, over the
  taper ratio ``q`` (forward or backward).
- :func:`linear_validity`: the linearised chain on a precompressed chain, over
  ``δ0/δ_dyn`` (:func:`chainode.loading_ratio`).

Each returns an :class:`xarray.Dataset` along its parameter with the errors, the wall
times of both models (median of ``repeats`` warm runs, side by side in one process) and
their ratio, and the largest parameter range in which the model is within ``tolerance``
(attributes ``valid_from`` / ``valid_to``). :func:`valid_range` reads it back.
``studies/reduced_models.py`` draws them.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .._validate import finite_array, finite_scalar
from ..chain import Chain
from ..errors import InputError
from ..scene import Scene

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["bca_validity", "linear_validity", "valid_range", "peak_velocity_error", "displacement_error"]


def _side_by_side(reduced, full, repeats: int):
    """Both models once untimed (warm-up, results), then ``repeats`` alternating timed runs; medians."""
    out_r, out_f = reduced(), full()
    tr, tf = [], []
    for _ in range(repeats):
        for fn, acc in ((reduced, tr), (full, tf)):
            t0 = time.perf_counter()
            fn()
            acc.append(time.perf_counter() - t0)
    return out_r, out_f, float(np.median(tr)), float(np.median(tf))


def peak_velocity_error(model, full) -> float:
    """Largest relative error of the beads' peak velocities, ``max_i |v̂_i − v̂_i,full| / v̂_i,full``."""
    vm = np.nanmax(model.velocity, axis=0)
    vf = np.nanmax(full.velocity, axis=0)
    ok = vf > 1e-12 * vf.max()
    return float(np.max(np.abs(vm[ok] - vf[ok]) / vf[ok]))


def displacement_error(model, full) -> float:
    """``max |x − x_full| / max |x_full|`` over every time and bead."""
    return float(np.nanmax(np.abs(model.displacement - full.displacement)) / np.nanmax(np.abs(full.displacement)))


def _arrival_error(model, full) -> float:
    """Relative error of the time at which the last bead's velocity peaks."""
    tm = model.time[int(np.nanargmax(model.velocity[:, -1]))] - model.time[0]
    tf = full.time[int(np.nanargmax(full.velocity[:, -1]))] - full.time[0]
    return float(abs(tm - tf) / tf)


def _check_values(name: str, values) -> np.ndarray:
    if isinstance(values, (str, bytes)) or np.ndim(values) != 1 or len(values) == 0:
        raise InputError(f"{name}: expected a non-empty sequence of numbers, got {values!r}")
    return finite_array(name, values, nonnegative=True)


def _repeats(repeats) -> int:
    if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
        raise InputError(f"repeats: expected a whole number >= 1, got {repeats!r}")
    return int(repeats)


def valid_range(ds: xr.Dataset, tolerance: float | None = None, error: str | None = None) -> tuple[float, float]:
    """The parameter range ``(lo, hi)`` of a validity map where the error stays within ``tolerance``.

    It is the longest run of consecutive parameter values, ending at the model's good
    end (largest taper or loading), whose error is at most ``tolerance``; ``(nan, nan)``
    if there is none.
    """
    tol = float(ds.attrs["tolerance"]) if tolerance is None else finite_scalar("tolerance", tolerance, positive=True)
    name = ds.attrs["criterion"] if error is None else error
    if name not in ds:
        raise InputError(f"error: {name!r} is not a variable of this validity map")
    par = ds.attrs["parameter"]
    x = np.asarray(ds[par].values, dtype=float)
    e = np.asarray(ds[name].values, dtype=float)
    good = np.isfinite(e) & (e <= tol)
    if not good[-1]:
        return float("nan"), float("nan")
    i = x.size - 1
    while i > 0 and good[i - 1]:
        i -= 1
    return float(x[i]), float(x[-1])


def _finish(ds, tolerance: float):
    lo, hi = valid_range(ds, tolerance)
    ds.attrs["valid_from"], ds.attrs["valid_to"] = lo, hi
    sel = np.isfinite(ds[ds.attrs["criterion"]].values) & (ds[ds.attrs["criterion"]].values <= tolerance)
    ds.attrs["speedup_where_valid"] = float(np.median(ds["speedup"].values[sel])) if sel.any() else float("nan")
    return ds


def bca_validity(tapers: Sequence[float] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7), *, n_beads: int = 10,
                 radius: float = 4e-3, velocity: float = 0.2, direction: str = "backward", method: str = "dp5",
                 rtol: float = 1e-10, n_out: int = 1001, tolerance: float = 0.01, repeats: int = 3) -> xr.Dataset:
    """The error of the binary-collision approximation on tapered chains, over the taper ratio.

    For each taper ``q`` a :func:`~chainode.tapered_chain` of ``n_beads`` steel beads is
    struck at ``velocity`` and followed until the pulse has passed the last bead (1.5 times
    the model's own arrival time there). Errors against the full solve (``method``,
    ``rtol``): ``displacement`` (the criterion: the whole field, ``max |x − x_full| / max |x_full|``),
    ``peak_velocity`` (largest relative error of the beads' peak velocities) and
    ``arrival`` (relative error of the time the last bead's velocity peaks).

    Measured (10 beads, 0.2 m/s): struck at the small end (``'backward'``) the error falls
    from 0.45 (uniform) through 0.10 (q = 0.2) to 1e-3 (q = 0.6); struck at the large end
    (``'forward'``) it grows with the taper, as the large beads keep pushing the small
    ones (several contacts act at once).

    Parameters
    ----------
    tapers : sequence of float
        Taper ratios in [0, 1), increasing.
    n_beads : int
        Beads per chain.
    radius : float
        Radius of the largest bead, in m.
    velocity : float
        Impact velocity of bead 1, in m s-1.
    direction : {'backward', 'forward'}
        See :func:`~chainode.tapered_chain`; default ``'backward'``, where the model is good.
    method, rtol : str, float
        The full model's solver.
    n_out : int
        Output times.
    tolerance : float
        The error below which the model counts as valid (default 1 %).
    repeats : int
        Timed runs of each model (median).

    Returns
    -------
    xarray.Dataset
        Along ``taper``: ``peak_velocity``, ``arrival``, ``displacement`` (errors),
        ``time_full``, ``time_reduced`` (s), ``speedup``.

    Examples
    --------
    >>> from chainode.reduced import bca_validity
    >>> ds = bca_validity((0.0, 0.6), n_beads=8, repeats=1, n_out=401)
    >>> e = ds.displacement.values                   # uniform: poor; strongly tapered: within 1 %
    >>> bool(e[0] > 0.2 and e[1] < 0.01), ds.attrs["valid_from"]
    (True, 0.6)
    """
    import xarray as xr

    from ..chain_builders import tapered_chain
    from ..solvers import solve

    q = _check_values("tapers", tapers)
    reps = _repeats(repeats)
    tol = finite_scalar("tolerance", tolerance, positive=True)
    rows = []
    for qi in q:
        chain = tapered_chain(n_beads, radius=radius, taper=float(qi), direction=direction)
        probe = Scene(chain, impact_velocity=velocity, t_end=1.0, n_out=2)
        est = solve(probe.with_(t_end=1e-2, n_out=20001), method="bca")
        t_arr = est.time[int(np.argmax(est.velocity[:, -1]))]
        scene = Scene(chain, impact_velocity=velocity, t_end=1.5 * t_arr, n_out=n_out,
                      quantities=("displacement", "velocity", "energy"))
        red, full, t_red, t_full = _side_by_side(lambda scene=scene: solve(scene, method="bca"),
                                                 lambda scene=scene: solve(scene, method=method, rtol=rtol), reps)
        rows.append((peak_velocity_error(red, full), _arrival_error(red, full), displacement_error(red, full),
                     t_full, t_red))
    a = np.array(rows)
    ds = xr.Dataset(
        {"peak_velocity": ("taper", a[:, 0], {"long_name": "largest relative error of the beads' peak velocities",
                                              "units": "1"}),
         "arrival": ("taper", a[:, 1], {"long_name": "relative error of the last bead's peak time", "units": "1"}),
         "displacement": ("taper", a[:, 2], {"long_name": "max |x - x_full| / max |x_full|", "units": "1"}),
         "time_full": ("taper", a[:, 3], {"long_name": f"wall time of the full solve ({method}, rtol {rtol:g})",
                                          "units": "s"}),
         "time_reduced": ("taper", a[:, 4], {"long_name": "wall time of the BCA", "units": "s"}),
         "speedup": ("taper", a[:, 3] / a[:, 4], {"long_name": "time_full / time_reduced", "units": "1"})},
        coords={"taper": ("taper", q, {"long_name": "taper ratio q: R_(i+1) = (1 - q) R_i", "units": "1"})},
        attrs={"title": f"validity map of the binary-collision approximation ({direction} tapered chains)",
               "model": "bca", "parameter": "taper", "criterion": "displacement", "tolerance": tol,
               "n_beads": int(n_beads), "direction": direction, "impact_velocity": float(velocity),
               "full_method": method, "full_rtol": float(rtol), "repeats": reps})
    return _finish(ds, tol)


def linear_validity(ratios: Sequence[float] = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0), *, n_beads: int = 30,
                    radius: float = 4e-3, velocity: float = 0.01, traversals: float = 1.0, method: str = "dp5",
                    rtol: float = 1e-10, n_out: int = 401, tolerance: float = 0.01,
                    repeats: int = 3) -> xr.Dataset:
    """The error of the linearised chain over the loading ratio ``δ0/δ_dyn``.

    For each ratio ``r`` a uniform steel chain with a wall at its far end is precompressed
    by the static force that gives contact 1 the overlap ``r δ_dyn`` (``δ_dyn`` the
    two-body overlap at ``velocity``, see :func:`chainode.loading_ratio`), struck at
    ``velocity`` and followed for ``traversals`` times the linear sound's travel time
    along the chain. The criterion is the whole displacement field,
    ``max |x − x_full| / max |x_full|``; ``velocity_error`` is the same for velocities.

    Parameters
    ----------
    ratios : sequence of float
        Loading ratios δ0/δ_dyn (> 0), increasing.
    n_beads, radius, velocity : int, float, float
        The chain (m) and the impact velocity (m s-1).
    traversals : float
        Window length in sound travel times ``n_beads d / c0``.
    method, rtol, n_out, tolerance, repeats
        As in :func:`bca_validity`.

    Returns
    -------
    xarray.Dataset
        Along ``loading_ratio``: ``displacement``, ``velocity_error``, ``time_full``,
        ``time_reduced``, ``speedup``, and ``static_force`` (N).

    Examples
    --------
    >>> from chainode.reduced import linear_validity
    >>> ds = linear_validity((0.3, 30.0), n_beads=10, repeats=1, n_out=101)
    >>> bool(ds.displacement.values[1] < 0.01 < ds.displacement.values[0])
    True
    """
    import xarray as xr

    from ..chain import two_body_collision
    from ..solvers import solve

    r = _check_values("ratios", ratios)
    if not (r > 0).all():
        raise InputError(f"ratios: every loading ratio must be > 0, got {r.tolist()}")
    reps = _repeats(repeats)
    tol = finite_scalar("tolerance", tolerance, positive=True)
    v = finite_scalar("velocity", velocity, positive=True, unit="m s-1")
    host = Chain.uniform(n_beads, radius=radius, right_wall="same")
    ddyn = two_body_collision(host.mass[0], host.mass[1], host.k[0], host.p[0], v)["delta_max"]
    rows = []
    for ri in r:
        F0 = float(host.k[0] * (ri * ddyn) ** host.p[0])
        chain = host.with_static_force(F0)
        d0 = chain.delta0[0]
        c0 = 2 * radius * np.sqrt(chain.p[0] * chain.k[0] * d0 ** (chain.p[0] - 1) / chain.mass[0])
        t_end = traversals * n_beads * 2 * radius / c0
        scene = Scene(chain, impact_velocity=v, t_end=t_end, n_out=n_out)
        red, full, t_red, t_full = _side_by_side(lambda scene=scene: solve(scene, method="linear"),
                                                 lambda scene=scene: solve(scene, method=method, rtol=rtol), reps)
        ev = float(np.max(np.abs(red.velocity - full.velocity)) / np.max(np.abs(full.velocity)))
        rows.append((displacement_error(red, full), ev, t_full, t_red, F0))
    a = np.array(rows)
    ds = xr.Dataset(
        {"displacement": ("loading_ratio", a[:, 0], {"long_name": "max |x - x_full| / max |x_full|", "units": "1"}),
         "velocity_error": ("loading_ratio", a[:, 1], {"long_name": "max |v - v_full| / max |v_full|", "units": "1"}),
         "time_full": ("loading_ratio", a[:, 2], {"long_name": f"wall time of the full solve ({method}, rtol {rtol:g})",
                                                  "units": "s"}),
         "time_reduced": ("loading_ratio", a[:, 3], {"long_name": "wall time of the linear model", "units": "s"}),
         "speedup": ("loading_ratio", a[:, 2] / a[:, 3], {"long_name": "time_full / time_reduced", "units": "1"}),
         "static_force": ("loading_ratio", a[:, 4], {"long_name": "precompression F0", "units": "N"})},
        coords={"loading_ratio": ("loading_ratio", r, {"long_name": "delta0 / delta_dyn of contact 1", "units": "1"})},
        attrs={"title": "validity map of the linearised chain (precompressed uniform chain, wall at the far end)",
               "model": "linear", "parameter": "loading_ratio", "criterion": "displacement", "tolerance": tol,
               "n_beads": int(n_beads), "impact_velocity": v, "traversals": float(traversals),
               "full_method": method, "full_rtol": float(rtol), "repeats": reps})
    return _finish(ds, tol)
