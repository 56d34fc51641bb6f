"""Self-similarity of the granular container: the paper's Fig. 2, collapsed and measured.

The paper's container (20 steel beads of 4 mm radius, 100 of 2 mm, 20 of 4 mm, free
ends) is struck at v0 = 0.2 m/s and at λ v0 for λ = 6 (the paper's text) and λ = 8
(its caption: 1.6 m/s). Without precompression

    X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0),     p = 3/2: λ^(4/5), λ^(1/5).

Each λ-run is sampled at the times that map onto the 0.2 m/s run's output times, so
the collapse residual compares samples, not interpolants. The script writes one
netCDF file (all runs, dims lam, time, bead), then draws every figure from that file:

- ``fig2_bead28.png``: bead 28's displacement against time (program units), raw and
  collapsed, with the collapse residual;
- ``collapse_all_beads.png``: the collapse residual of every bead;
- ``spacetime.png``: bead against time with the velocity as colour, 0.2 and 1.6 m/s
  side by side, raw and rescaled.

It prints the collapse residual and the exponents fitted from the runs beside theory.

Run ``python studies/self_similarity.py`` (about half a minute on two cores) or with
``--quick`` (seconds; looser tolerance, fewer samples).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from _shared import BEAD, PU, T_END, V0, pyplot, write_summary  # noqa: F401  (re-exported for other studies)

import chainode as cn
from chainode.plotting import save_figure

#: The velocity factors: 1 (the reference), 6 (the paper's text), 8 (its caption's 1.6 m/s).
LAMS = (1.0, 6.0, 8.0)

DEFAULTS = {"method": "RK45", "rtol": 1e-13, "n_out": 2001}
QUICK = {"method": "RK45", "rtol": 1e-8, "n_out": 201}

NC_NAME = "self_similarity.nc"


def run(out: Path, *, method: str, rtol: float, n_out: int, verbose: bool = True) -> dict:
    """Solve the sweep, print the numbers, write the netCDF file; return the numbers."""
    out.mkdir(parents=True, exist_ok=True)
    chain = cn.Chain.container()
    scene = cn.Scene(chain, impact_velocity=V0, t_end=PU.to_si(T_END, "time"), n_out=n_out)
    t0 = time.perf_counter()
    sweep = cn.lambda_sweep(scene, LAMS, method=method, rtol=rtol, atol="fixed")
    wall = time.perf_counter() - t0
    res = cn.collapse_residual(sweep)
    fit = cn.fit_exponents(sweep)
    e = cn.scaling_exponents(cn.chain_exponent(chain))
    f6, f8 = e.factors(6.0), e.factors(8.0)
    numbers = {
        "collapse_max": res.max, "collapse_rms": res.rms,
        **{f"collapse_max_lam{lm:g}": float(m) for lm, m in zip(res.lams, res.per_lam_max) if lm != 1.0},
        "collapse_max_bead28": float(res.per_bead_max[list(res.bead).index(BEAD)]),
        "fit_amplitude": fit.amplitude, "fit_time": fit.time,
        "fit_amplitude_stderr": fit.amplitude_stderr, "fit_time_stderr": fit.time_stderr,
        "fit_amplitude_loo": fit.amplitude_loo, "fit_time_loo": fit.time_loo,
        "fit_interpolation_error": fit.interpolation_error,
        "theory_amplitude": e.amplitude, "theory_time": e.time,
        "max_energy_error": max(tr.energy_error for tr in sweep.runs),
    }
    ds = cn.to_dataset(list(sweep.runs), lam=list(sweep.lams), attrs={
        "title": "Self-similarity of the granular container (20 x 4 mm, 100 x 2 mm, 20 x 4 mm steel beads)",
        "comment": ("Runs at lam x 0.2 m/s sampled at times that map onto one scaled grid; the paper's text says "
                    "lam = 6, its caption's 1.6 m/s means lam = 8: both are run. Collapse residuals are relative "
                    "to the largest displacement of the 0.2 m/s run."),
        "references": "Coste, Falcon & Fauve, PRE 56, 6104 (1997); the granular-container paper",
        "sweep_atol": "fixed: the 0.2 m/s scene's default absolute tolerance for every run",
        **{k: float(v) for k, v in numbers.items()},
    })
    path = cn.save_dataset(ds, out / NC_NAME, overwrite=True)
    if verbose:
        print("chainode: self-similarity of the granular container")
        print(f"  runs             v0 = {V0} m/s times lam = {', '.join(f'{x:g}' for x in LAMS)}; {method}, "
              f"rtol {rtol:g}, fixed atol; {n_out} samples up to t = {T_END} program time units; {wall:.1f} s")
        print("  theory (p = 1.5) X(t; lam v0) = lam^(2/(p+1)) X(lam^((p-1)/(p+1)) t; v0): amplitude "
              f"lam^{e.amplitude:g}, time lam^{e.time:g}")
        print(f"                   lam = 6: x {f6['amplitude']:.5f}, t / {f6['time']:.5f};  "
              f"lam = 8: x {f8['amplitude']:.5f}, t / {f8['time']:.5f}")
        print(f"  {res}")
        print(f"  bead {BEAD}: collapse residual {numbers['collapse_max_bead28']:.3e}")
        print(f"  fitted exponents  amplitude {fit.amplitude:.10f} (theory {e.amplitude:.10f}, "
              f"diff {fit.amplitude_error:+.2e}, stderr {fit.amplitude_stderr:.1e}, leave-one-lam-out "
              f"{fit.amplitude_loo:.1e})")
        print(f"                    time      {fit.time:.10f} (theory {e.time:.10f}, diff {fit.time_error:+.2e}, "
              f"stderr {fit.time_stderr:.1e}, leave-one-lam-out {fit.time_loo:.1e})")
        print(f"                    interpolation-error bound {fit.interpolation_error:.1e} (cubic Hermite, "
              "every other sample)")
        print(f"  energy error     {numbers['max_energy_error']:.2e} (largest of the runs)")
        print("  the paper: its text says lam = 6, its Fig. 2 caption's 0.2 and 1.6 m/s mean lam = 8; both "
              "collapse equally well, so the figure cannot tell them apart -- only the velocities can.")
        print(f"  wrote {path}")
    return numbers


# ----------------------------------------------------------------------------- files
# ----------------------------------------------------------------------------- figures
def make_figures(nc_path: Path, out: Path) -> list[Path]:
    """Draw the figures from the saved netCDF file ``nc_path`` into ``out``."""
    plt = pyplot()
    ds = cn.load_dataset(nc_path)
    rs = cn.rescale_dataset(ds)
    res = cn.collapse_residual(ds)
    lams = [float(x) for x in ds.lam.values]
    written = []
    colours = {1.0: "k", 6.0: "tab:blue", 8.0: "tab:red"}
    ls = {1.0: "-", 6.0: "--", 8.0: ":"}

    def label(lm):
        return f"λ = {lm:g} ({V0 * lm:g} m/s)"

    # Fig. 2: bead 28, raw and collapsed
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    for lm in lams:
        t = PU.from_si(ds.time_phys.sel(lam=lm).values, "time")
        x = PU.from_si(ds.displacement.sel(lam=lm, bead=BEAD).values, "length")
        ax[0].plot(t, x, ls[lm], color=colours.get(lm), label=label(lm))
        ts = PU.from_si(rs.time_phys.sel(lam=lm).values, "time")
        xs = PU.from_si(rs.displacement.sel(lam=lm, bead=BEAD).values, "length")
        ax[1].plot(ts, xs, ls[lm], color=colours.get(lm), label=label(lm))
    x1 = rs.displacement.sel(lam=1.0).values
    scale = float(np.max(np.abs(x1)))
    for lm in lams[1:]:
        d = np.abs(rs.displacement.sel(lam=lm, bead=BEAD).values - rs.displacement.sel(lam=1.0, bead=BEAD).values)
        ax[2].semilogy(PU.from_si(rs.time_phys.sel(lam=1.0).values, "time"), np.maximum(d / scale, 1e-18),
                       color=colours.get(lm), label=f"λ = {lm:g}")
    ax[0].set(xlabel="t (program units)", ylabel=f"x_{BEAD} (program units)", title=f"bead {BEAD}, raw")
    ax[1].set(xlabel="λ^(1/5) t (program units)", ylabel=f"λ^(-4/5) x_{BEAD} (program units)",
              title=f"bead {BEAD}, collapsed")
    ax[2].set(xlabel="λ^(1/5) t (program units)", ylabel="|rescaled − reference| / max|x|",
              title=f"collapse residual, bead {BEAD}")
    for a in ax:
        a.legend(fontsize=8)
    fig.suptitle(f"granular container struck at 0.2 m/s and λ × 0.2 m/s: collapse residual {res.max:.2e} "
                 f"({ds.attrs.get('solver_method', '')}, rtol {ds.attrs.get('rtol', float('nan')):g})")
    fig.tight_layout()
    p = out / "fig2_bead28.png"
    save_figure(fig, p, dpi=120)
    written.append(p)

    # the collapse of every bead
    fig, ax = plt.subplots(figsize=(8, 4))
    bead = ds.bead.values
    for lm in lams[1:]:
        d = np.abs(rs.displacement.sel(lam=lm).values - x1) / scale
        ax.semilogy(bead, np.nanmax(d, axis=0), color=colours.get(lm), label=f"λ = {lm:g}: max over time")
        ax.semilogy(bead, np.sqrt(np.nanmean(d**2, axis=0)), "--", color=colours.get(lm),
                    label=f"λ = {lm:g}: RMS over time")
    ax.axvspan(20.5, 120.5, color="0.92", zorder=0, label="small beads")
    ax.set(xlabel="bead", ylabel="|rescaled − reference| / max|x|", title="collapse of every bead")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out / "collapse_all_beads.png"
    save_figure(fig, p, dpi=120)
    written.append(p)

    # space-time picture: velocity as colour, 0.2 and 1.6 m/s, raw and rescaled
    pair = [lams[0], lams[-1]]
    fig, ax = plt.subplots(2, 2, figsize=(12, 8), sharey=True)
    for row, (data, kind) in enumerate(((ds, "raw"), (rs, "rescaled"))):
        vmax = max(float(np.nanmax(np.abs(data.velocity.sel(lam=lm).values))) for lm in pair)
        vmax = PU.from_si(0.25 * vmax, "velocity")
        for col, lm in enumerate(pair):
            t = PU.from_si(data.time_phys.sel(lam=lm).values, "time")
            v = PU.from_si(data.velocity.sel(lam=lm).values, "velocity")
            im = ax[row, col].pcolormesh(t, bead, v.T, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="nearest",
                                         rasterized=True)
            tl = "t" if kind == "raw" else "λ^(1/5) t"
            vl = "v" if kind == "raw" else "v / λ"
            ax[row, col].set(xlabel=f"{tl} (program units)", title=f"{kind}: {label(lm)}")
            ax[row, col].set_xlim(0.0, T_END)   # one clock per row: the raw 1.6 m/s run is faster
            if col == 0:
                ax[row, col].set_ylabel("bead")
            fig.colorbar(im, ax=ax[row, col], label=f"{vl} (program units)", extend="both")
    fig.suptitle("the wave in the container: velocity of every bead (colour clipped at 25 % of the peak)")
    fig.tight_layout()
    p = out / "spacetime.png"
    save_figure(fig, p, dpi=110)
    written.append(p)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/self_similarity"),
                    help="output folder (default out/self_similarity)")
    ap.add_argument("--quick", action="store_true", help="a fast, looser run (seconds)")
    ap.add_argument("--method", default=None, help=f"integration method (default {DEFAULTS['method']}; "
                    f"available: {', '.join(cn.available_methods())})")
    ap.add_argument("--rtol", type=float, default=None, help=f"relative tolerance (default {DEFAULTS['rtol']:g}, "
                    f"quick {QUICK['rtol']:g})")
    ap.add_argument("--n-out", type=int, default=None, help=f"output samples (default {DEFAULTS['n_out']}, "
                    f"quick {QUICK['n_out']})")
    args = ap.parse_args(argv)
    cfg = dict(QUICK if args.quick else DEFAULTS)
    for k in ("method", "rtol", "n_out"):
        if getattr(args, k) is not None:
            cfg[k] = getattr(args, k)
    run(args.out, **cfg)
    for p in make_figures(args.out / NC_NAME, args.out):
        print(f"  wrote {p}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
