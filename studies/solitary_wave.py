"""The discrete solitary wave beside Nesterenko's continuum wave, measured.

A uniform steel chain (radius 4 mm) is struck at several impact velocities. For each run
:func:`chainode.wave_diagnostics` measures the leading wave on the middle third of the
chain — speed from the event-located peak times, peak bead velocity ``v_m``, peak force,
FWHM — and puts Nesterenko's wave at the measured ``v_m`` beside it. The study reports the
differences as measured and fits ``V ∝ F_m^γ`` (Nesterenko: γ = 1/6).

Files (``--out``, default ``out/solitary_wave``): ``solitary_wave.nc`` (the table over
``v0`` and the velocity pulse of the middle bead of the first run on a time grid),
then ``solitary_wave.png`` drawn from it. ``--quick`` runs in seconds.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
from _shared import pyplot, study_main, write_summary

import chainode as cn
from chainode.plotting import save_figure

KEYS = ("speed", "peak_velocity", "peak_force", "width_beads", "nesterenko_speed", "nesterenko_force",
        "nesterenko_width", "speed_difference", "force_difference", "width_difference", "peak_velocity_spread")
DEFAULTS = {"n_beads": 60, "velocities": (0.05, 0.1, 0.2, 0.4, 0.8, 1.6), "rtol": 1e-10, "method": "dp5"}
QUICK = {"n_beads": 30, "velocities": (0.1, 0.8), "rtol": 1e-9, "method": "dp5"}


def run(out: Path, *, n_beads: int, velocities, rtol: float, method: str, verbose: bool = True) -> Path:
    import xarray as xr

    out.mkdir(parents=True, exist_ok=True)
    chain = cn.Chain.uniform(n_beads, radius=4e-3)
    diags, profile = [], None
    for v0 in velocities:
        t_end = 8e-4 * n_beads / 60 * (v0 / 0.2) ** -0.2
        scene = cn.Scene(chain, impact_velocity=v0, t_end=t_end, n_out=5)
        traj = cn.solve(scene, method=method, rtol=rtol)
        d = cn.wave_diagnostics(traj)
        diags.append(d)
        if profile is None:          # the pulse at the middle bead, by the method's own output
            mid = int(d.attrs["middle_bead"])
            t_pk = float(d.peak_time.sel(bead=mid))
            tau = np.linspace(-3, 3, 241) * float(d.fwhm_time)
            Y = cn.states_at(traj, t_pk + tau)
            profile = (tau, Y[:, 2 * (mid - 1) + 1], float(d.speed), float(d.peak_velocity), mid)
    fit = cn.speed_force_law(diags)
    tau, v, V, vm, mid = profile
    w = cn.nesterenko_wave(chain, vm)
    table = {k: (("v0",), np.array([float(d[k]) for d in diags]), dict(diags[0][k].attrs)) for k in KEYS}
    ds = xr.Dataset(
        {**table,
         "pulse_velocity": (("tau",), v, {"long_name": f"velocity of bead {mid} (first run)", "units": "m s-1"}),
         "nesterenko_pulse": (("tau",), w.velocity(w.speed * tau), {"long_name": "Nesterenko's pulse at the "
                                                                    "measured v_m", "units": "m s-1"})},
        coords={"v0": ("v0", np.asarray(velocities, dtype=float), {"long_name": "impact velocity", "units": "m s-1"}),
                "tau": ("tau", tau, {"long_name": "time from the located peak", "units": "s"})},
        attrs={"title": "The discrete solitary wave beside Nesterenko's continuum wave",
               "comment": (f"uniform steel chain of {n_beads} beads of radius 4 mm; speed from the event-located "
                           f"peak times on beads {diags[0].attrs['stretch']}; Nesterenko at the measured v_m."),
               "solver_method": method, "rtol": float(rtol), "speed_force_exponent": fit["exponent"],
               "speed_force_exponent_stderr": fit["stderr"], "sound_speed": w.sound_speed})
    path = write_summary(ds, out / "solitary_wave.nc")
    if verbose:
        print(f"chainode: the solitary wave on {n_beads} steel beads ({method}, rtol {rtol:g}), beads "
              f"{diags[0].attrs['stretch']}")
        for v0, d in zip(velocities, diags):
            print(f"  v0 = {v0:<5g} v_m/v0 = {float(d.peak_velocity) / v0:.5f}  speed {float(d.speed):8.3f} m/s "
                  f"(Nesterenko {float(d.nesterenko_speed):8.3f}: {100 * float(d.speed_difference):+.3f} %)  "
                  f"F_m {100 * float(d.force_difference):+.2f} %  FWHM {float(d.width_beads):.3f} d "
                  f"({100 * float(d.width_difference):+.2f} %)")
        print(f"  V ∝ F_m^γ: γ = {fit['exponent']:.8f} ± {fit['stderr']:.1e} (Nesterenko 1/6 = {1 / 6:.8f})")
        print(f"  wrote {path}")
    return path


def make_figures(nc_path: Path, out: Path) -> list[Path]:
    """Draw ``solitary_wave.png`` from ``solitary_wave.nc``."""
    from chainode.encoding import read_netcdf

    plt = pyplot()
    ds = read_netcdf(nc_path)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    t = ds.tau.values * 1e6
    ax[0].plot(t, ds.pulse_velocity / ds.pulse_velocity.max(), "o", ms=3, label="chain (dp5, dense output)")
    ax[0].plot(t, ds.nesterenko_pulse / ds.pulse_velocity.max(), "-", label="Nesterenko at the measured v_m")
    ax[0].set(xlabel="t − t_peak (µs)", ylabel="v / v_m", title="velocity pulse of one bead")
    ax[0].legend(fontsize=8)
    ax[1].semilogx(ds.v0, 100 * ds.speed_difference, "o-", label="speed")
    ax[1].semilogx(ds.v0, 100 * ds.force_difference, "s-", label="peak force")
    ax[1].semilogx(ds.v0, 100 * ds.width_difference, "^-", label="FWHM")
    ax[1].axhline(0, color="0.6", lw=0.8)
    ax[1].set(xlabel="v0 (m/s)", ylabel="chain / continuum − 1 (%)", title="measured against Nesterenko")
    ax[1].legend(fontsize=8)
    ax[2].loglog(ds.peak_force, ds.speed, "o")
    F = np.geomspace(float(ds.peak_force.min()), float(ds.peak_force.max()), 50)
    g = ds.attrs["speed_force_exponent"]
    ax[2].loglog(F, float(ds.speed[0]) * (F / float(ds.peak_force[0])) ** g, "-",
                 label=f"fit: V ∝ F_m^{g:.6f}")
    ax[2].set(xlabel="peak force F_m (N)", ylabel="speed V (m/s)", title="V ∝ F_m^(1/6)")
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    p = out / "solitary_wave.png"
    save_figure(fig, p, dpi=100)
    return [p]


def main(argv: list[str] | None = None) -> int:
    return study_main(__doc__, "solitary_wave", run, make_figures, DEFAULTS, QUICK, argv,
                      quick_help="a shorter chain, two velocities (seconds)", docs_prefix="")


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
