"""The granular container as an absorber: how much energy enters and stays in the small beads.

The container (``Chain.container``: N1 large beads of radius a, L small beads of radius
b, N2 large beads) is struck at bead 1. For each chain this study measures, with
event-located times and the method's own states (:mod:`chainode.events`):

- ``transmitted``: the fraction of the impact's energy beyond the first interface (into
  the small section and past it) at the end of the first passage — when the wave
  reaches the last small bead (:func:`chainode.interface_transfer`);
- ``trapped``: the fraction left in the small section when the leading wave reaches the
  chain's last bead (:func:`chainode.trapped_energy`).

Against the radius ratio b/a (L = 100), against the number L of small beads
(b/a = 1/2), against the loading ratio δ0/δ_dyn of a loaded container (a static force
F0 on bead 1, a wall at the right), and — the check — against the impact velocity of
the unloaded container: self-similarity says that the fractions do not depend on v0
(the windows scale as v0^(-1/5), the event-located times exactly), and the study
measures how far they do.

Files (``--out``, default ``out/container_energy``): ``container_energy.nc`` first,
then ``container_energy.png`` drawn from it. ``--quick`` runs in well under a minute.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from _shared import PU, pyplot, study_main, write_summary

import chainode as cn
from chainode.energy_transfer import default_sections
from chainode.plotting import save_figure

V0 = 0.2
A = 4e-3

DEFAULTS = {"method": "dp5", "rtol": 1e-9, "ratios": (0.3, 0.4, 0.5, 0.6, 0.75, 0.9),
            "n_small": (10, 25, 50, 100, 200), "n_small_ratio": 100, "loadings": tuple(np.logspace(-4, 0, 5)),
            "velocities": (0.05, 0.2, 0.8, 1.6), "n_large": 20}
QUICK = {"method": "dp5", "rtol": 1e-8, "ratios": (0.5, 0.75), "n_small": (10, 20), "n_small_ratio": 20,
         "loadings": (1e-3, 1e-1), "velocities": (0.2, 1.6), "n_large": 8}


def _window(chain: cn.Chain, v0: float) -> float:
    """A window (s) long enough for the wave to cross ``chain`` at ``v0``.

    The paper's container (0.72 m of beads) is crossed by t ≈ 1.4 program time units at
    0.2 m/s; the wave speed hardly depends on the bead size (c is a material constant), and
    scales as v0^(1/5).
    """
    length = float(np.sum(2 * chain.radius))
    return PU.to_si(2.2, "time") * length / 0.72 * (v0 / V0) ** -0.2


def measure(chain: cn.Chain, v0: float, *, method: str, rtol: float) -> dict[str, float]:
    """``transmitted`` and ``trapped`` (see the module docs) of one container at ``v0``."""
    secs = default_sections(chain)
    (_, left_end), (_, mid_end) = secs["left"], secs["middle"]
    t_end = _window(chain, v0)
    for _ in range(3):
        scene = cn.Scene(chain, impact_velocity=v0, t_end=t_end, n_out=11)
        traj = cn.solve(scene, method=method, rtol=rtol)
        arr = cn.arrival_times(traj, beads=[left_end, mid_end, chain.n_beads])
        if np.isfinite(arr.sel(bead=chain.n_beads).item()):
            break
        t_end *= 1.5
    t_mid, t_last = float(arr.sel(bead=mid_end)), float(arr.sel(bead=chain.n_beads))
    tr = cn.interface_transfer(traj, left_end, time=t_mid)
    return {"transmitted": float(tr.energy_transmitted), "reflected": float(tr.energy_reflected),
            "momentum_transmitted": float(tr.momentum_transmitted),
            "trapped": cn.trapped_energy(traj, "middle", time=t_last),
            "t_mid": t_mid, "t_last": t_last, "energy_error": traj.energy_error}


def run(out: Path, *, method: str, rtol: float, ratios, n_small, n_small_ratio, loadings, velocities,
        n_large, verbose: bool = True) -> Path:
    import xarray as xr
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    keys = ("transmitted", "trapped", "reflected", "momentum_transmitted", "energy_error")
    t0 = time.perf_counter()
    jobs = ([("ratio", q) for q in ratios] + [("n_small", n) for n in n_small]
            + [("loading", q) for q in loadings] + [("velocity", v) for v in velocities])
    res: dict[str, list[dict]] = {"ratio": [], "n_small": [], "loading": [], "velocity": []}
    F0s, ddyn = [], None
    for kind, val in tqdm(jobs, desc="container_energy", disable=not verbose, leave=False):
        if kind == "ratio":
            chain = cn.Chain.container(n_large, n_small_ratio, n_large, r_large=A, r_small=val * A)
            res[kind].append(measure(chain, V0, method=method, rtol=rtol))
        elif kind == "n_small":
            chain = cn.Chain.container(n_large, int(val), n_large, r_large=A, r_small=A / 2)
            res[kind].append(measure(chain, V0, method=method, rtol=rtol))
        elif kind == "loading":
            base = cn.Chain.container(n_large, n_small_ratio, n_large, r_large=A, r_small=A / 2, right_wall="same")
            ddyn = cn.two_body_collision(base.mass[0], base.mass[1], base.k[0], float(base.p[0]), V0)["delta_max"]
            F0 = base.static_force_for_overlap(val * ddyn, contact=1)
            F0s.append(F0)
            res[kind].append(measure(base.with_static_force(F0), V0, method=method, rtol=rtol))
        else:
            chain = cn.Chain.container(n_large, n_small_ratio, n_large, r_large=A, r_small=A / 2)
            res[kind].append(measure(chain, float(val), method=method, rtol=rtol))
    wall = time.perf_counter() - t0

    def var(kind, key, long):
        return ((kind,), np.array([r[key] for r in res[kind]]), {"long_name": long, "units": "1"})

    data = {}
    for kind in res:
        for key in keys:
            data[f"{key}_by_{kind}"] = var(kind, key, f"{key.replace('_', ' ')} against {kind.replace('_', ' ')}")
    vel = np.array([r["transmitted"] for r in res["velocity"]])
    trp = np.array([r["trapped"] for r in res["velocity"]])
    spread_t = float((vel.max() - vel.min()) / vel.mean())
    spread_r = float((trp.max() - trp.min()) / trp.mean())
    ds = xr.Dataset(data, coords={
        "ratio": ("ratio", np.asarray(ratios, dtype=float), {"long_name": "radius ratio b/a", "units": "1"}),
        "n_small": ("n_small", np.asarray(n_small, dtype=np.int64), {"long_name": "number of small beads L",
                                                                      "units": "1"}),
        "loading": ("loading", np.asarray(loadings, dtype=float), {"long_name": "loading ratio delta0/delta_dyn "
                                                                   "of contact 1", "units": "1"}),
        "velocity": ("velocity", np.asarray(velocities, dtype=float), {"long_name": "impact velocity v0",
                                                                       "units": "m s-1"}),
    })
    ds["static_force"] = ("loading", np.asarray(F0s, dtype=float), {"long_name": "static force F0", "units": "N"})
    ds.attrs = {"title": "The granular container as an absorber: energy transmitted into and trapped in the "
                         "small beads",
                "comment": (f"transmitted: energy beyond the first interface when the wave reaches the last small "
                            f"bead; trapped: energy in the small section when it reaches the last bead; both as "
                            f"fractions of the impact energy, event-located times. {n_large} large beads of "
                            f"radius {A} m on each side; v0 = {V0} m/s unless swept; L = {n_small_ratio} for the "
                            "ratio and loading sweeps, b/a = 1/2 for the L and velocity sweeps; loaded: wall at "
                            "the right, F0 on bead 1."),
                "solver_method": method, "rtol": float(rtol), "n_large": int(n_large),
                "n_small_fixed": int(n_small_ratio), "wall_time": wall,
                "velocity_spread_transmitted": spread_t, "velocity_spread_trapped": spread_r}
    path = write_summary(ds, out / "container_energy.nc")
    if verbose:
        print(f"chainode: the container as an absorber ({method}, rtol {rtol:g}; {len(jobs)} chains, {wall:.1f} s)")
        for kind, coord in (("ratio", "b/a"), ("n_small", "L"), ("loading", "delta0/delta_dyn"), ("velocity", "v0")):
            for x, r in zip(ds[kind].values, res[kind]):
                print(f"  {coord:>16} = {x:<9.3g} transmitted {r['transmitted']:.5f}  trapped {r['trapped']:.5f}  "
                      f"(energy error {r['energy_error']:.1e})")
        print(f"  unloaded, v0 from {min(velocities)} to {max(velocities)} m/s: the fractions differ by "
              f"{spread_t:.2e} (transmitted) and {spread_r:.2e} (trapped), relative: self-similar to the solver's "
              "accuracy" if max(spread_t, spread_r) < 1e-4 else "")
        print(f"  wrote {path}")
    return path


def make_figures(nc_path: Path, out: Path) -> list[Path]:
    """Draw ``container_energy.png`` from the saved ``container_energy.nc``."""
    from chainode.encoding import read_netcdf

    plt = pyplot()
    ds = read_netcdf(nc_path)
    fig, ax = plt.subplots(1, 4, figsize=(17, 4))
    n_fixed = int(ds.attrs["n_small_fixed"])
    panels = (("ratio", f"b/a (L = {n_fixed})", False),
              ("n_small", "number of small beads L (b/a = 1/2)", True),
              ("loading", f"δ0/δ_dyn (loaded, L = {n_fixed})", True),
              ("velocity", "v0 (m/s), unloaded", True))
    for a, (kind, label, logx) in zip(ax, panels):
        x = ds[kind].values
        a.plot(x, ds[f"transmitted_by_{kind}"], "o-", label="transmitted past the first interface")
        a.plot(x, ds[f"trapped_by_{kind}"], "s-", label="trapped in the small beads")
        if logx:
            from matplotlib.ticker import NullFormatter, ScalarFormatter

            a.set_xscale("log")
            if kind != "loading":
                a.xaxis.set_major_formatter(ScalarFormatter())
                a.xaxis.set_minor_formatter(NullFormatter())
                a.set_xticks(x)
        a.set(xlabel=label, ylabel="fraction of the impact energy", ylim=(0, 1.05))
        a.grid(alpha=0.3)
    ax[3].set_title(f"spread over v0: {ds.attrs['velocity_spread_transmitted']:.1e} / "
                    f"{ds.attrs['velocity_spread_trapped']:.1e}", fontsize=9)
    ax[0].legend(fontsize=8)
    fig.suptitle("the granular container as an absorber (event-located passages, energy summed over beads)")
    fig.tight_layout()
    p = out / "container_energy.png"
    save_figure(fig, p, dpi=100)
    return [p]


def main(argv: list[str] | None = None) -> int:
    return study_main(__doc__, "container_energy", run, make_figures, DEFAULTS, QUICK, argv,
                      quick_help="small chains, a few points (under a minute)", docs_prefix="")


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
