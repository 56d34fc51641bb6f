"""Solitary-wave diagnostics, and Nesterenko's long-wave solitary wave beside them.

Nesterenko's continuum limit of a chain of beads of diameter ``d`` and mass ``m``
under ``F = k δ^p`` has the solitary wave (strain ``ξ = δ/d``, ``s`` the distance from
its centre)

    ξ(s) = ξ_m cos^{2/(p−1)}(π s / L)   for −L/2 ≤ s ≤ L/2,
    V = c (2/(p+1))^{1/2} ξ_m^{(p−1)/2},   c² = k d^{p+1} / m,
    L = π d / (p−1) · (p (p+1) / 6)^{1/2}

(Hertz, p = 3/2: ``V = (16/25)^{1/5} c^{4/5} v_m^{1/5}``, ``L = 4.97 d``). Its bead
velocity is ``v = V ξ``, so the peak velocity ``v_m = V ξ_m`` fixes the wave:
:func:`nesterenko_wave`. The wave of a chain struck at ``v0`` has ``v_m`` near
``0.68 v0``; the formula must be fed ``v_m``, not ``v0``.

:func:`wave_diagnostics` measures the wave of any solved scene on a stretch of equal
beads — speed from the event-located peak times along the stretch, peak velocity and
force, width (FWHM of the velocity pulse, in metres and beads) — and reports the
continuum values at the measured ``v_m`` beside them, with their differences.
:func:`pulse_train` splits the chain's energy at one time into the pulses that carry
it; :func:`speed_force_law` fits ``V ∝ F_m^γ`` over runs (Nesterenko: ``γ = (p−1)/(2p)``,
1/6 for Hertz).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from ._validate import exponent, finite_scalar
from .errors import InputError
from .trajectory import Trajectory

__all__ = ["NesterenkoWave", "nesterenko_wave", "wave_diagnostics", "pulse_train", "speed_force_law", "wave_report",
           "bead_centres"]


@dataclass(frozen=True)
class NesterenkoWave:
    """Nesterenko's long-wave solitary wave of a uniform chain (SI units).

    Attributes
    ----------
    k : float
        Contact constant, in N m-p.
    p : float
        Contact exponent (> 1).
    diameter : float
        Bead diameter, in m.
    mass : float
        Bead mass, in kg.
    peak_velocity : float
        The wave's peak bead velocity ``v_m``, in m s-1.
    """

    k: float
    p: float
    diameter: float
    mass: float
    peak_velocity: float

    @property
    def sound_speed(self) -> float:
        """``c = (k d^(p+1) / m)^(1/2)``, in m s-1 (4267 m s-1 for steel Hertz spheres)."""
        return math.sqrt(self.k * self.diameter ** (self.p + 1.0) / self.mass)

    @property
    def speed(self) -> float:
        """Wave speed ``V = (2/(p+1))^(1/(p+1)) c^(2/(p+1)) v_m^((p−1)/(p+1))``, in m s-1."""
        p, c, v = self.p, self.sound_speed, self.peak_velocity
        return (2.0 / (p + 1.0)) ** (1.0 / (p + 1.0)) * c ** (2.0 / (p + 1.0)) * v ** ((p - 1.0) / (p + 1.0))

    @property
    def strain(self) -> float:
        """Peak strain ``ξ_m = v_m / V`` (dimensionless)."""
        return self.peak_velocity / self.speed

    @property
    def overlap(self) -> float:
        """Peak overlap ``δ_m = ξ_m d``, in m."""
        return self.strain * self.diameter

    @property
    def force(self) -> float:
        """Peak contact force ``F_m = k δ_m^p``, in N."""
        return self.k * self.overlap ** self.p

    @property
    def width(self) -> float:
        """Length ``L`` of the wave's support, in m (Hertz: 4.97 diameters)."""
        p = self.p
        return math.pi * self.diameter / (p - 1.0) * math.sqrt(p * (p + 1.0) / 6.0)

    @property
    def fwhm(self) -> float:
        """Full width at half maximum of the velocity (and strain) profile, in m."""
        q = 2.0 / (self.p - 1.0)
        return 2.0 * self.width / math.pi * math.acos(0.5 ** (1.0 / q))

    def velocity(self, s: float | np.ndarray) -> np.ndarray:
        """The bead velocity (m s-1) at distance ``s`` (m) from the wave's centre."""
        s = np.asarray(s, dtype=float)
        arg = np.pi * s / self.width
        out = self.peak_velocity * np.cos(np.clip(arg, -np.pi / 2, np.pi / 2)) ** (2.0 / (self.p - 1.0))
        return np.where(np.abs(arg) <= np.pi / 2, out, 0.0)


def nesterenko_wave(chain: Any, peak_velocity: float, bead: int = 1) -> NesterenkoWave:
    """Nesterenko's solitary wave of peak bead velocity ``peak_velocity`` (m s-1).

    Parameters
    ----------
    chain : Chain or Scene
        The chain; its beads ``bead`` and ``bead + 1`` and their contact set ``d``,
        ``m``, ``k`` and ``p`` (they must have equal radius and mass).
    peak_velocity : float
        The wave's peak bead velocity ``v_m`` (> 0), in m s-1 — measured, for instance
        by :func:`wave_diagnostics`; not the impact velocity.
    bead : int
        1-based label of a bead of the uniform stretch.

    Examples
    --------
    >>> import chainode as cn
    >>> w = cn.nesterenko_wave(cn.Chain.uniform(10, radius=4e-3), 0.136)
    >>> round(w.sound_speed), round(w.width / 8e-3, 2)
    (4267, 4.97)
    """
    from .chain import Chain
    from .scene import Scene

    if isinstance(chain, Scene):
        chain = chain.chain
    if not isinstance(chain, Chain):
        raise InputError(f"chain: expected a Chain or Scene, got {type(chain).__name__}")
    v = finite_scalar("peak_velocity", peak_velocity, positive=True, unit="m s-1")
    if isinstance(bead, (bool, np.bool_)) or not isinstance(bead, (int, np.integer)) or not 1 <= bead < chain.n_beads:
        raise InputError(f"bead: expected a bead label 1..{chain.n_beads - 1} with a right neighbour, got {bead!r}")
    i = int(bead) - 1
    if chain.radius[i] != chain.radius[i + 1] or chain.mass[i] != chain.mass[i + 1]:
        raise InputError(f"bead: beads {bead} and {bead + 1} differ; the continuum wave needs a stretch of equal beads")
    return NesterenkoWave(k=float(chain.k[i]), p=exponent("p", chain.p[i]), diameter=2.0 * float(chain.radius[i]),
                          mass=float(chain.mass[i]), peak_velocity=v)


def bead_centres(chain) -> np.ndarray:
    """Positions (m) of the bead centres at rest, bead 1's at 0 (overlaps neglected)."""
    r = np.asarray(chain.radius, dtype=float)
    return np.concatenate([[0.0], np.cumsum(r[:-1] + r[1:])])


def _stretch(chain, beads) -> np.ndarray:
    """The bead labels of a uniform stretch: given, or the middle third of the longest run."""
    r, m = np.asarray(chain.radius), np.asarray(chain.mass)
    if beads is not None:
        if isinstance(beads, (str, bytes)) or np.ndim(beads) != 1 or len(beads) < 3:
            raise InputError(f"beads: expected at least 3 consecutive bead labels of equal beads, got {beads!r}")
        bl = np.array([int(b) for b in beads])
        if np.any(np.diff(bl) != 1) or bl[0] < 1 or bl[-1] > chain.n_beads:
            raise InputError(f"beads: expected consecutive labels within 1..{chain.n_beads}, got {list(beads)!r}")
        i = bl - 1
        if np.any(r[i] != r[i[0]]) or np.any(m[i] != m[i[0]]):
            raise InputError("beads: the stretch must hold beads of one radius and mass")
        return bl
    best, i = (0, 0), 0
    while i < r.size:
        j = i
        while j + 1 < r.size and r[j + 1] == r[i] and m[j + 1] == m[i]:
            j += 1
        if j - i > best[1] - best[0]:
            best = (i, j)
        i = j + 1
    a, b = best
    n = b - a + 1
    if n < 6:
        raise InputError("beads: the chain has no stretch of 6 or more equal beads; give beads=")
    return np.arange(a + n // 3, a + 2 * n // 3 + 1) + 1


def wave_diagnostics(source: Trajectory, beads: Sequence[int] | None = None, *,
                     resolution: int | None = None) -> xr.Dataset:
    """The leading solitary wave measured on a stretch of equal beads, beside the continuum.

    Parameters
    ----------
    source : Trajectory
        A solved scene (solved again to locate events, see :func:`chainode.locate_events`).
    beads : sequence of int, optional
        Consecutive labels of equal beads where the wave has formed; default the middle
        third of the chain's longest run of equal beads.
    resolution : int, optional
        Detection samples per fastest contact time.

    Returns
    -------
    xarray.Dataset
        Scalars: ``speed`` (fit of the bead centres against the peak-velocity times,
        m s-1) and ``speed_stderr``; ``peak_velocity`` (mean over the stretch) and
        ``peak_velocity_spread`` ((max − min)/mean: small when the wave is steady);
        ``peak_force`` (mean over the stretch's contacts, N); ``fwhm_time`` (s) and
        ``width`` (= speed × fwhm_time, m) and ``width_beads`` of the velocity pulse at
        the middle bead; the continuum wave at the measured ``v_m``:
        ``nesterenko_speed``, ``nesterenko_force``, ``nesterenko_width`` (its FWHM, m);
        and the relative differences ``speed_difference``, ``force_difference``,
        ``width_difference`` (measured/continuum − 1). Per bead: ``peak_time``,
        ``bead_peak_velocity``.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(40, radius=4e-3), impact_velocity=0.2, t_end=5.5e-4, n_out=5)
    >>> d = cn.wave_diagnostics(cn.solve(scene, method="dp5", rtol=1e-9))
    >>> bool(abs(d.speed_difference) < 0.02), bool(abs(d.peak_velocity / 0.2 - 0.68) < 0.02)
    (True, True)
    """
    from .events import DEFAULT_RESOLUTION, SolveSpec, _locate, _Locator, solve_spec

    if not isinstance(source, (Trajectory, SolveSpec)):
        raise InputError(f"source: expected a Trajectory or SolveSpec, got {type(source).__name__}")
    spec = solve_spec(source)
    scene = spec.scene
    if scene.striker is not None:
        raise InputError("source: wave_diagnostics does not support a striker yet; use impact_velocity")
    chain = scene.chain
    bl = _stretch(chain, beads)
    cl = bl[:-1]
    res = DEFAULT_RESOLUTION if resolution is None else resolution
    loc = _Locator(spec, bl, cl, res, "velocity")
    ev = _locate(loc, None, 0.01, peaks=True, contacts=True)
    t_pk, v_pk, f_pk = ev["peak_velocity_time"], ev["peak_velocity"], ev["peak_force"]
    ok = np.isfinite(t_pk) & (t_pk > scene.t_start) & (t_pk < scene.t_end)
    if ok.sum() < 3:
        raise InputError(f"beads: the wave's peak passes fewer than 3 of beads {bl[0]}..{bl[-1]} within the window; "
                         "lengthen t_end or choose beads nearer the impact")
    x = bead_centres(chain)[bl - 1]
    A = np.vstack([t_pk[ok], np.ones(ok.sum())]).T
    coef, *_ = np.linalg.lstsq(A, x[ok], rcond=None)
    speed = float(coef[0])
    resid = x[ok] - A @ coef
    n = int(ok.sum())
    stderr = float(math.sqrt(resid @ resid / max(n - 2, 1) / np.sum((t_pk[ok] - t_pk[ok].mean()) ** 2))) \
        if n > 2 else float("nan")
    vm = float(np.mean(v_pk[ok]))
    spread = float((v_pk[ok].max() - v_pk[ok].min()) / vm)
    fm = float(np.nanmean(f_pk))
    # FWHM at the middle bead: where v rises through and falls back through v_peak / 2
    mid = int(np.flatnonzero(ok)[ok.sum() // 2])
    ids = loc.bi[[mid]]
    half = 0.5 * v_pk[mid]
    rise = loc.crossing_brackets("arrival", ids, "rise", thr=np.array([half]))
    j_pk = int(np.searchsorted(loc.t, t_pk[mid]))
    fall = loc.crossing_brackets("fall", ids, "fall", thr=np.array([-half]), after=np.array([j_pk]))
    r = loc.run()
    for name, arr in (("rise", rise), ("fall", fall)):
        owner, roots = r[name]
        arr[owner] = roots
    fwhm_t = float(fall[0] - rise[0])
    width = speed * fwhm_t
    d = 2.0 * float(chain.radius[bl[0] - 1])
    w = nesterenko_wave(chain, vm, int(bl[0]))

    def scalar(v, units, long_name):
        return ((), float(v), {"units": units, "long_name": long_name})

    return xr.Dataset(
        {"speed": scalar(speed, "m s-1", "wave speed from the peak times along the stretch"),
         "speed_stderr": scalar(stderr, "m s-1", "standard error of the fitted speed"),
         "peak_velocity": scalar(vm, "m s-1", "peak bead velocity v_m (mean over the stretch)"),
         "peak_velocity_spread": scalar(spread, "1", "(max - min) / mean of the peak velocities"),
         "peak_force": scalar(fm, "N", "peak contact force (mean over the stretch)"),
         "fwhm_time": scalar(fwhm_t, "s", "FWHM of the velocity pulse at the middle bead"),
         "width": scalar(width, "m", "FWHM of the velocity pulse in space (speed x fwhm_time)"),
         "width_beads": scalar(width / d, "1", "FWHM in bead diameters"),
         "nesterenko_speed": scalar(w.speed, "m s-1", "Nesterenko's speed at the measured v_m"),
         "nesterenko_force": scalar(w.force, "N", "Nesterenko's peak force at the measured v_m"),
         "nesterenko_width": scalar(w.fwhm, "m", "FWHM of Nesterenko's velocity profile"),
         "speed_difference": scalar(speed / w.speed - 1, "1", "measured / continuum speed - 1"),
         "force_difference": scalar(fm / w.force - 1, "1", "measured / continuum peak force - 1"),
         "width_difference": scalar(width / w.fwhm - 1, "1", "measured / continuum FWHM - 1"),
         "peak_time": ("bead", t_pk, {"units": "s", "long_name": "event-located time of the peak velocity"}),
         "bead_peak_velocity": ("bead", v_pk, {"units": "m s-1", "long_name": "peak velocity of the bead"})},
        coords={"bead": ("bead", bl, {"long_name": "bead label (1-based)"})},
        attrs={"stretch": f"{bl[0]}-{bl[-1]}", "middle_bead": int(bl[mid]), "sound_speed": w.sound_speed,
               "impact_velocity": float(scene.impact_velocity)},
    )


def pulse_train(source: Trajectory, time: float | None = None, beads: Sequence[int] | None = None, *,
                min_fraction: float = 0.01) -> xr.Dataset:
    """The pulses that carry the energy at one time: count, amplitudes, energy fractions.

    The energy of every bead (:func:`chainode.energy_transfer.bead_energies`, from the
    method's own state at ``time``) is split along the chain at the minima between its
    local maxima; each maximum holding at least ``min_fraction`` of the largest is a
    pulse. A pulse's energy is the sum over its beads.

    Parameters
    ----------
    source : Trajectory
    time : float, optional
        In s; default ``t_end``.
    beads : sequence of int, optional
        ``(first, last)`` bead labels of the range to analyse; default the whole chain.
    min_fraction : float
        Smallest pulse (its largest bead energy, relative to the largest), in (0, 1).

    Returns
    -------
    xarray.Dataset
        On ``pulse`` (0 = the leading one, furthest along the chain): ``position`` (bead
        of the pulse's largest energy), ``first_bead``, ``last_bead``,
        ``amplitude`` (largest bead speed, m s-1), ``energy`` (J), ``energy_fraction``
        (of the energy in the range); attribute ``range_energy_fraction`` (the range's
        share of the chain's energy).
    """
    from .energy_transfer import bead_energies
    from .events import states_at

    if not isinstance(source, Trajectory):
        raise InputError(f"source: expected a Trajectory, got {type(source).__name__}")
    scene = source.scene
    off = scene.label_offset
    M = scene.model_chain.n_beads
    t = scene.t_end if time is None else finite_scalar("time", time, unit="s")
    if not scene.t_start <= t <= scene.t_end:
        raise InputError(f"time: {t!r} s is outside the window [{scene.t_start!r}, {scene.t_end!r}] s")
    frac = finite_scalar("min_fraction", min_fraction, positive=True)
    if not frac < 1:
        raise InputError(f"min_fraction: must lie in (0, 1), got {frac!r}")
    if beads is None:
        a, b = off, off + M - 1
    else:
        if np.ndim(beads) != 1 or len(beads) != 2:
            raise InputError(f"beads: expected a (first, last) pair of bead labels, got {beads!r}")
        a, b = (int(v) for v in beads)
        if not off <= a < b <= off + M - 1:
            raise InputError(f"beads: expected {off} <= first < last <= {off + M - 1}, got {beads!r}")
    Y = states_at(source, [t])[0]
    K, U = bead_energies(Y, scene.kernel_params())
    e_all = K + U
    e = e_all[a - off:b - off + 1]
    v = np.abs(Y[1::2][a - off:b - off + 1])
    emax = e.max(initial=0.0)
    peaks = [i for i in range(e.size)
             if e[i] >= frac * emax and e[i] > 0 and (i == 0 or e[i] > e[i - 1])
             and (i == e.size - 1 or e[i] >= e[i + 1])]
    # boundaries: the smallest bead energy between consecutive peaks
    bounds = [0]
    for p0, p1 in zip(peaks[:-1], peaks[1:]):
        bounds.append(p0 + 1 + int(np.argmin(e[p0 + 1:p1 + 1])))
    bounds.append(e.size)
    rows = []
    for k, pk in enumerate(peaks):
        lo, hi = bounds[k], bounds[k + 1]
        rows.append((pk, lo, hi - 1, v[lo:hi].max(), e[lo:hi].sum()))
    rows = rows[::-1]      # the leading pulse first
    total = e.sum() if e.sum() > 0 else 1.0
    chain_total = e_all.sum() if e_all.sum() > 0 else 1.0
    arr = np.array(rows, dtype=float).reshape(-1, 5)
    return xr.Dataset(
        {"position": ("pulse", arr[:, 0].astype(int) + a, {"long_name": "bead of the pulse's largest energy"}),
         "first_bead": ("pulse", arr[:, 1].astype(int) + a, {"long_name": "first bead of the pulse"}),
         "last_bead": ("pulse", arr[:, 2].astype(int) + a, {"long_name": "last bead of the pulse"}),
         "amplitude": ("pulse", arr[:, 3], {"long_name": "largest bead speed in the pulse", "units": "m s-1"}),
         "energy": ("pulse", arr[:, 4], {"long_name": "energy of the pulse (sum over its beads)", "units": "J"}),
         "energy_fraction": ("pulse", arr[:, 4] / total, {"long_name": "pulse energy / energy in the range",
                                                          "units": "1"})},
        coords={"pulse": ("pulse", np.arange(arr.shape[0]), {"long_name": "pulse index (0 = leading)"})},
        attrs={"time": float(t), "range": f"{a}-{b}", "range_energy_fraction": float(e.sum() / chain_total),
               "count": int(arr.shape[0])},
    )


def speed_force_law(diagnostics: Sequence[xr.Dataset]) -> dict:
    """Fit ``V ∝ F_m^γ`` over the results of :func:`wave_diagnostics` (several impact velocities).

    Returns
    -------
    dict
        ``exponent`` γ and its standard error ``stderr`` from a least-squares fit of
        ``log V`` against ``log F_m``; ``expected`` = ``(p−1)/(2p)`` (1/6 for Hertz)
        is added by the caller who knows p — here the Hertz value is not assumed.
    """
    if isinstance(diagnostics, xr.Dataset) or len(diagnostics) < 2:
        raise InputError("diagnostics: give the wave_diagnostics of at least two runs (impact velocities)")
    V = np.array([float(d["speed"]) for d in diagnostics])
    F = np.array([float(d["peak_force"]) for d in diagnostics])
    if np.unique(F).size < 2:
        raise InputError("diagnostics: the runs must differ in peak force (impact velocity)")
    A = np.vstack([np.log(F), np.ones(F.size)]).T
    coef, *_ = np.linalg.lstsq(A, np.log(V), rcond=None)
    r = np.log(V) - A @ coef
    n = F.size
    se = math.sqrt(r @ r / (n - 2) / np.sum((np.log(F) - np.log(F).mean()) ** 2)) if n > 2 else float("nan")
    return {"exponent": float(coef[0]), "stderr": float(se), "prefactor": float(math.exp(coef[1]))}


def _interfaces(scene) -> list[int]:
    """Contact labels between consecutive runs of equal beads."""
    from .energy_transfer import default_sections

    secs = [v for k, v in default_sections(scene).items() if k != "striker"]
    return [last for (_, last), _ in zip(secs[:-1], secs[1:])]


def wave_report(source: Any, *, resolution: int | None = None) -> xr.Dataset:
    """Every diagnostic of this package for one run, or each run of a dataset (along ``lam``).

    Combines :func:`chainode.locate_events` (on every bead and contact),
    :func:`wave_diagnostics` (variables prefixed ``wave_``, on the chain's longest
    stretch of equal beads; absent if the wave does not cross it in the window), the
    energy fraction of each section (:func:`chainode.energy_transfer.default_sections`)
    at ``t_end``, and :func:`chainode.interface_transfer` at each interface between
    sections (on ``interface``, where the passage ends inside the window). What
    ``chainode waves FILE`` prints and writes. Costs some 50–150 solves of the run.

    Parameters
    ----------
    source : Trajectory, SolveSpec or xarray.Dataset
    resolution : int, optional
        Detection samples per fastest contact time.

    Returns
    -------
    xarray.Dataset
    """
    from .energy_transfer import bead_energies, default_sections, interface_transfer
    from .events import DEFAULT_RESOLUTION, _sources, locate_events, states_at

    res = DEFAULT_RESOLUTION if resolution is None else resolution
    parts = []
    for lam, spec in _sources(source):
        scene = spec.scene
        ds = locate_events(spec, resolution=res)
        try:
            diag = wave_diagnostics(spec, resolution=res)
        except InputError:
            diag = None
        if diag is not None:
            for name, v in diag.data_vars.items():
                if v.dims == ():
                    ds[f"wave_{name}"] = v
            ds.attrs["wave_stretch"] = diag.attrs["stretch"]
        secs = {k: v for k, v in default_sections(scene).items()}
        Y = states_at(spec, [scene.t_start, scene.t_end])
        K, U = bead_energies(Y, scene.kernel_params())
        E = K + U
        e0 = E[0].sum() if E[0].sum() != 0 else 1.0
        off = scene.label_offset
        ds["section_energy_fraction"] = ("section", np.array([E[1, a - off:b - off + 1].sum() / e0
                                                              for a, b in secs.values()]),
                                         {"units": "1", "long_name": "energy fraction of the section at t_end"})
        ds = ds.assign_coords(section=("section", np.array(list(secs), dtype=object), {"long_name": "section"}),
                              section_first=("section", np.array([a for a, _ in secs.values()])),
                              section_last=("section", np.array([b for _, b in secs.values()])))
        rows, labels = [], []
        for c in _interfaces(scene):
            try:
                tr = interface_transfer(spec, c)
            except InputError:
                continue
            labels.append(c)
            rows.append([float(tr[k]) for k in ("energy_transmitted", "energy_reflected", "momentum_transmitted",
                                                "momentum_reflected", "passage_end")])
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        for k, name in enumerate(("energy_transmitted", "energy_reflected", "momentum_transmitted",
                                  "momentum_reflected")):
            ds[f"interface_{name}"] = ("interface", arr[:, k], {"units": "1", "long_name": name.replace("_", " ")
                                                                + " (fraction of what the impact launched)"})
        ds["interface_passage_end"] = ("interface", arr[:, 4], {"units": "s",
                                                                "long_name": "end of the first passage"})
        ds = ds.assign_coords(interface=("interface", np.array(labels, dtype=int),
                                         {"long_name": "contact label of the interface"}))
        ds.attrs["impact_velocity"] = float(scene.impact_velocity)
        parts.append((lam, ds))
    if parts[0][0] is None:
        return parts[0][1]
    out = xr.concat([d.expand_dims(lam=[lam]) for lam, d in parts], dim="lam", combine_attrs="drop_conflicts",
                    coords="different", compat="equals", join="outer")
    return out
