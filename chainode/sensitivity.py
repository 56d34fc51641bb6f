"""Sensitivity of a scene to its initial condition: perturbation growth, tangent equations.

A solver's local error of relative size ``rtol`` made early in a run grows like any
other perturbation of the state. How fast perturbations grow is a property of the scene,
not of the solver, and it says where a given tolerance stops meaning anything.
:func:`perturbation_growth` measures it by integrating the tangent (variational)
equations ``ẇ = J(y(t)) w`` beside the chain, with the banded Jacobian of
:mod:`chainode.kernel`, for a few random initial perturbations ``w(t0)`` of every
bead's displacement and velocity, in the scaled max norm

    ‖w‖ = max( max_i |w_x,i| / X, max_i |w_v,i| / V ),

``X`` and ``V`` the scene's characteristic displacement and velocity
(:meth:`Scene.characteristic_scales`). The growth factor ``G(t)`` is the largest
``‖w(t)‖ / ‖w(t0)‖`` over the directions, the finite-time Lyapunov exponent
``ln G(t) / (t − t0)``. The tangent equations are the perturbation's exact linearisation:
no finite perturbation size and no solver noise enter (twin runs at a perturbed ``v0``
measure mostly the solver's own error, and a change of ``v0`` alone is no probe anyway:
without precompression it is a rescaling of the solution, which grows only linearly).

:meth:`PerturbationGrowth.horizon` turns ``G`` into a statement about tolerances: the
first time at which a relative error ``tolerance`` made at the impact has grown to
``target`` (default 1 %). Beyond it a run at that tolerance is not a trajectory of the
scene any more, whatever its energy says; only statistical statements survive.

Examples
--------
>>> import chainode as cn
>>> walls = cn.Scene(cn.Chain.uniform(20, left_wall="same", right_wall="same"),
...                  impact_velocity=0.2, t_end=1.5e-3, n_out=151)    # five traverses
>>> g = cn.perturbation_growth(walls, rtol=1e-6)
>>> bool(g.max_growth > 1e3), bool(g.horizon(1e-6) < walls.t_end)      # walls: chaotic
(True, True)
>>> free = cn.perturbation_growth(cn.Scene(cn.Chain.uniform(20), impact_velocity=0.2, t_end=3e-4, n_out=101),
...                               rtol=1e-6)
>>> bool(free.max_growth < 1e3), free.horizon(1e-8)                       # one traverse: tame
(True, inf)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from . import kernel
from ._validate import finite_scalar
from .errors import InputError, SolverError
from .scene import Scene

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["PerturbationGrowth", "perturbation_growth"]


@dataclass(frozen=True, eq=False)
class PerturbationGrowth:
    """How small perturbations grow along a scene (see :func:`perturbation_growth`).

    Attributes
    ----------
    time : ndarray, shape (n_times,)
        Output times, s.
    growth : ndarray, shape (n_times,)
        ``G(t) = ‖Δy(t)‖ / ‖Δy(t0)‖`` in the scaled max norm.
    growth_displacement : ndarray, shape (n_times,)
        The displacement part alone, ``max_i |w_x,i(t)| / X`` (largest over directions).
    ftle : ndarray, shape (n_times,)
        ``ln G(t) / (t − t0)``, s-1 (NaN at ``t0``).
    directions : int
        Number of random initial perturbations.
    method : str
    rtol : float
    t0 : float
        The start time, s.
    nfev : int
        Evaluations of the joint right-hand side.
    """

    time: np.ndarray
    growth: np.ndarray
    growth_displacement: np.ndarray
    ftle: np.ndarray
    directions: int
    method: str
    rtol: float
    t0: float
    nfev: int

    @property
    def max_growth(self) -> float:
        """Largest ``G(t)`` over the window."""
        return float(np.nanmax(self.growth))

    @property
    def final_ftle(self) -> float:
        """``ln G(t_end) / (t_end − t0)``, s-1: the finite-time Lyapunov exponent of the window."""
        return float(self.ftle[-1])

    def horizon(self, tolerance: float, target: float = 1e-2) -> float:
        """First time (s) at which ``tolerance · G(t) ≥ target``; ``inf`` if not in the window.

        A relative error ``tolerance`` made at the impact (a solver's local error at that
        ``rtol``, a perturbation of the initial condition) has then grown to ``target``.
        Errors made all along the run add to it, so this is an upper bound on how long a
        run at that tolerance stays within ``target``.
        """
        tol = finite_scalar("tolerance", tolerance, positive=True)
        tgt = finite_scalar("target", target, positive=True)
        hit = np.flatnonzero(tol * self.growth >= tgt)
        return float(self.time[hit[0]]) if hit.size else math.inf

    def at(self, t: float) -> float:
        """``G`` at time ``t`` (s), linearly interpolated."""
        t = finite_scalar("t", t, unit="s")
        if not self.time[0] <= t <= self.time[-1]:
            raise InputError(f"t: {t!r} s is outside the window [{self.time[0]:.6g}, {self.time[-1]:.6g}] s")
        return float(np.interp(t, self.time, self.growth))

    def to_dataset(self) -> "xr.Dataset":
        """An :class:`xarray.Dataset` on ``time`` (``growth``, ``growth_displacement``, ``ftle``)."""
        import xarray as xr

        ds = xr.Dataset(
            {"growth": (("time",), self.growth, {"long_name": "perturbation growth factor G(t)", "units": "1"}),
             "growth_displacement": (("time",), self.growth_displacement,
                                     {"long_name": "growth of the displacement part of the perturbation",
                                      "units": "1"}),
             "ftle": (("time",), self.ftle, {"long_name": "finite-time Lyapunov exponent ln G / (t - t0)",
                                             "units": "s-1"})},
            coords={"time": ("time", self.time, {"long_name": "output time", "units": "s"})},
            attrs={"directions": self.directions, "method": self.method, "rtol": self.rtol, "t0": self.t0})
        ds["time"].encoding["_FillValue"] = None
        return ds

    def __str__(self) -> str:
        return (f"perturbation growth over [{self.t0:.4g}, {self.time[-1]:.4g}] s: max G = {self.max_growth:.3g}, "
                f"final FTLE {self.final_ftle:.3g} s-1 ({self.directions} tangent directions, {self.method} "
                f"rtol {self.rtol:g})")


@numba.njit(cache=True, nogil=True)
def _tangent_rhs(z, dz, ab, P, n, k, uband):
    """``[ẏ; J(y) W]`` of the joint state ``z = [y; W.ravel()]`` (``W`` of shape (n, k)), in place.

    The chain's right-hand side and its banded Jacobian come from :mod:`chainode.kernel`;
    this only multiplies the band (``ab[uband + i − j, j] = J[i, j]``) into ``W``.
    """
    kernel.rhs(z[:n], dz[:n], P)
    kernel.jacobian_banded(z[:n], ab, P)
    dz[n:] = 0.0
    for r in range(ab.shape[0]):
        off = r - uband                                  # i − j
        for j in range(max(0, -off), min(n, n - off)):
            a = ab[r, j]
            if a != 0.0:
                i = j + off
                for c in range(k):
                    dz[n + i * k + c] += a * z[n + j * k + c]


def perturbation_growth(scene: Scene, *, rtol: float = 1e-7, directions: int = 4, seed: int = 0,
                        method: str = "DOP853") -> PerturbationGrowth:
    """Growth of small perturbations along ``scene``, from the tangent equations.

    Parameters
    ----------
    scene : Scene
        Any scene (its output times are where ``G`` is sampled).
    rtol : float
        Relative tolerance of the joint integration of the chain and its tangents
        (default 1e-7: the growth is a ratio, a few digits are plenty; on 20 beads
        between walls rtol 1e-6 and 1e-9 give growth factors within a factor 3 of each
        other where they reach 1e8).
    directions : int
        Number of random initial perturbations (default 4): each has a component along
        the fastest-growing direction, so the largest growth of a few is a good
        estimate of the leading one.
    seed : int
        Seed of the random directions.
    method : {'DOP853', 'RK45'}
        scipy integrator of the joint system.

    Returns
    -------
    PerturbationGrowth
    """
    from scipy.integrate import solve_ivp

    from .kernel import LBAND, UBAND

    if not isinstance(scene, Scene):
        raise InputError(f"scene: expected a chainode Scene, got {type(scene).__name__}")
    rtol = finite_scalar("rtol", rtol, positive=True)
    if not 1e-13 <= rtol < 1e-2:
        raise InputError(f"rtol: expected a tolerance in [1e-13, 1e-2), got {rtol!r}")
    if isinstance(directions, (bool, np.bool_)) or not isinstance(directions, (int, np.integer)) or directions < 1:
        raise InputError(f"directions: expected a whole number >= 1, got {directions!r}")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"seed: expected a whole number, got {seed!r}")
    if method not in ("DOP853", "RK45"):
        raise InputError(f"method: expected 'DOP853' or 'RK45', got {method!r}")
    scene.chain.check_static_equilibrium()
    P = scene.kernel_params()
    y0 = scene.initial_state()
    n = y0.size
    k = int(directions)
    X, V = scene.characteristic_scales()
    scale = np.empty(n)
    scale[0::2], scale[1::2] = X, V
    rng = np.random.default_rng(int(seed))
    W0 = rng.uniform(-1.0, 1.0, size=(n, k))
    W0 /= np.max(np.abs(W0), axis=0, keepdims=True)
    W0 *= scale[:, None]                              # unit scaled max norm
    ab = np.zeros((LBAND + UBAND + 1, n))

    def f(t, z):
        dz = np.empty_like(z)
        _tangent_rhs(z, dz, ab, P, n, k, UBAND)
        return dz

    z0 = np.concatenate([y0, W0.ravel()])
    atol = np.concatenate([rtol * scale / np.sqrt(n), np.repeat(rtol * scale / np.sqrt(n), k)])
    times = np.asarray(scene.times)
    sol = solve_ivp(f, (scene.t_start, scene.t_end), z0, method=method, t_eval=times, rtol=rtol, atol=atol)
    if not sol.success:
        raise SolverError(f"perturbation_growth: the tangent integration failed: {sol.message}")
    W = sol.y[n:].T.reshape(times.size, n, k)         # (time, state, direction)
    norms = np.max(np.abs(W) / scale[None, :, None], axis=1)
    G = np.max(norms, axis=1)
    Gx = np.max(np.max(np.abs(W[:, 0::2]) / X, axis=1), axis=1)
    t0 = scene.t_start
    with np.errstate(divide="ignore", invalid="ignore"):
        ftle = np.where(times > t0, np.log(G) / (times - t0), np.nan)
    return PerturbationGrowth(time=times, growth=G, growth_displacement=Gx, ftle=ftle, directions=k,
                              method=method, rtol=float(rtol), t0=float(t0), nfev=int(sol.nfev))
