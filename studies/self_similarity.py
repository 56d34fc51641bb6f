"""Self-similarity of the granular container: the paper's Fig. 2, collapsed and measured.

The paper's container (20 steel beads of 4 mm radius, 100 of 2 mm, 20 of 4 mm, free
ends) is struck at v0 = 0.2 m/s and at λ v0 for λ = 6 (the paper's text) and λ = 8
(its caption: 1.6 m/s). Without precompression

    X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0),     p = 3/2: λ^(4/5), λ^(1/5).

Each λ-run is sampled at the times that map onto the 0.2 m/s run's output times, so
the collapse residual compares samples, not interpolants. The same λ-runs are also
solved over the whole window on the 0.2 m/s run's clock (the raw picture: the scaled
grid of the 1.6 m/s run ends at t = 2/8^(1/5) ≈ 1.3). The script writes two netCDF
files (``self_similarity.nc``: the runs on the scaled grid; ``self_similarity_raw.nc``:
the runs over the whole window; dims lam, time, bead) and ``self_similarity_collapse.nc``
(every collapse measure, labelled), then draws every figure from them:

- ``fig1_container.png``: the container drawn from the chain itself (radii to scale);
- ``fig2_bead28.png``: bead 28's displacement against time, raw over the whole window
  and collapsed, and the collapse residual of its displacement and velocity;
- ``collapse_all_beads.png``: the collapse measures of every bead (displacement,
  velocity over the first traverse, event-located arrival times);
- ``spacetime.png``: bead against time with the velocity as colour, 0.2 and 1.6 m/s
  side by side, raw and rescaled.

It prints the collapse residual and the exponents fitted from the runs (with their
standard errors) beside theory. Axes are in the paper's program units (1 = 10 µm,
1.0102 ms, 9.899 mm/s).

Run ``python studies/self_similarity.py`` (about half a minute on two cores) or with
``--quick`` (seconds; looser tolerance, fewer samples).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from _shared import BEAD, PU, T_END, V0, pyplot, save_whole_window_runs, study_main, write_summary

import chainode as cn
from chainode.plotting import axis_label, plot_chain, plot_collapse_along_chain, positive_part, save_figure

#: The velocity factors: 1 (the reference), 6 (the paper's text), 8 (its caption's 1.6 m/s).
LAMS = (1.0, 6.0, 8.0)

DEFAULTS = {"method": "dp5", "rtol": 1e-13, "n_out": 2001}
QUICK = {"method": "dp5", "rtol": 1e-8, "n_out": 201}

NC_NAME = "self_similarity.nc"
RAW_NAME = "self_similarity_raw.nc"
COLLAPSE_NAME = "self_similarity_collapse.nc"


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
    # what the reference run can be trusted for: its global error, estimated by solving it again
    # tighter (or, at the tightest tolerance, with a second method)
    check = {} if rtol >= 1e-11 else {"method": "DOP853", "rtol": 1e-13}
    est = cn.verify(sweep.runs[0], **check)
    e = cn.scaling_exponents(cn.chain_exponent(chain))
    f6, f8 = e.factors(6.0), e.factors(8.0)
    numbers = {
        "collapse_max": res.max,
        "collapse_rms": res.rms,
        **{f"collapse_max_lam{lm:g}": float(m) for lm, m in zip(res.lams, res.per_lam_max) if lm != 1.0},
        "collapse_max_bead28": float(res.per_bead_max[list(res.bead).index(BEAD)]),
        "fit_amplitude": fit.amplitude,
        "fit_time": fit.time,
        "fit_amplitude_stderr": fit.amplitude_stderr,
        "fit_time_stderr": fit.time_stderr,
        "fit_amplitude_loo": fit.amplitude_loo,
        "fit_time_loo": fit.time_loo,
        "fit_interpolation_error": fit.interpolation_error,
        "theory_amplitude": e.amplitude,
        "theory_time": e.time,
        "max_energy_error": max(tr.energy_error for tr in sweep.runs),
        "verify_displacement": est.displacement,
        "verify_velocity": est.velocity,
        "verify_arrival": est.arrival_relative,
        "velocity_bead_first_traverse": res.measure("velocity", "bead", "first_traverse"),
        "arrival_shift_max": res.arrival_shift_max,
    }
    ds = cn.to_dataset(
        list(sweep.runs),
        lam=list(sweep.lams),
        attrs={
            "title": "Self-similarity of the granular container (20 x 4 mm, 100 x 2 mm, 20 x 4 mm steel beads)",
            "comment": (
                "Runs at lam x 0.2 m/s sampled at times that map onto one scaled grid; the paper's text says "
                "lam = 6, its caption's 1.6 m/s means lam = 8: both are run. Collapse residuals are relative "
                "to the largest displacement of the 0.2 m/s run."
            ),
            "references": "Coste, Falcon & Fauve, PRE 56, 6104 (1997); the granular-container paper",
            "sweep_atol": "fixed: the 0.2 m/s scene's default absolute tolerance for every run",
            **{k: float(v) for k, v in numbers.items()},
        },
    )
    path = cn.save_dataset(ds, out / NC_NAME, overwrite=True)
    cd = res.data.copy()
    cd.attrs.update(
        {
            "title": "Collapse measures of the granular container (lam = 1, 6, 8)",
            "comment": "chainode.collapse_residual(...).data of the runs in self_similarity.nc",
        }
    )
    write_summary(cd, out / COLLAPSE_NAME)
    # the same runs over the whole window on one clock, for the raw picture
    save_whole_window_runs(
        scene,
        LAMS,
        out / RAW_NAME,
        method=method,
        rtol=rtol,
        attrs={
            "title": "The granular container struck at lam x 0.2 m/s, every run over the whole window",
            "comment": "The runs of self_similarity.nc on one physical output grid (not the scaled one)",
            "references": "Coste, Falcon & Fauve, PRE 56, 6104 (1997); the granular-container paper",
        },
    )
    if verbose:
        print("chainode: self-similarity of the granular container")
        print(
            f"  runs             v0 = {V0} m/s times lam = {', '.join(f'{x:g}' for x in LAMS)}; {method}, "
            f"rtol {rtol:g}, fixed atol; {n_out} samples up to t = {T_END} program time units; {wall:.1f} s"
        )
        print(
            "  theory (p = 1.5) X(t; lam v0) = lam^(2/(p+1)) X(lam^((p-1)/(p+1)) t; v0): amplitude "
            f"lam^{e.amplitude:g}, time lam^{e.time:g}"
        )
        print(
            f"                   lam = 6: x {f6['amplitude']:.5f}, t / {f6['time']:.5f};  "
            f"lam = 8: x {f8['amplitude']:.5f}, t / {f8['time']:.5f}"
        )
        print(f"  {res}")
        print(f"  bead {BEAD}: collapse residual {numbers['collapse_max_bead28']:.3e}")
        print(
            f"  the wave: velocity per bead (first traverse) {numbers['velocity_bead_first_traverse']:.3e}, "
            f"event-located arrival times (relative) {numbers['arrival_shift_max']:.3e}"
        )
        print(
            f"  fitted exponents  amplitude {fit.amplitude:.10f} (theory {e.amplitude:.10f}, "
            f"diff {fit.amplitude_error:+.2e}, stderr {fit.amplitude_stderr:.1e}, leave-one-lam-out "
            f"{fit.amplitude_loo:.1e})"
        )
        print(
            f"                    time      {fit.time:.10f} (theory {e.time:.10f}, diff {fit.time_error:+.2e}, "
            f"stderr {fit.time_stderr:.1e}, leave-one-lam-out {fit.time_loo:.1e})"
        )
        print(
            f"                    interpolation-error bound {fit.interpolation_error:.1e} (cubic Hermite, "
            "every other sample)"
        )
        print(f"  energy error     {numbers['max_energy_error']:.2e} (largest of the runs)")
        print(f"  the 0.2 m/s run: {est}")
        print(
            "  the paper: its text says lam = 6, its Fig. 2 caption's 0.2 and 1.6 m/s mean lam = 8; both "
            "collapse equally well, so the figure cannot tell them apart -- only the velocities can."
        )
        print(f"  wrote {path}")
    return numbers


# ----------------------------------------------------------------------------- figures
def _label(lm: float) -> str:
    return f"λ = {lm:g} ({V0 * lm:g} m/s)"


COLOURS = {1.0: "k", 6.0: "tab:blue", 8.0: "tab:red"}
STYLES = {1.0: "-", 6.0: "--", 8.0: ":"}


def make_figures(nc_path: Path, out: Path) -> list[Path]:
    """Draw the figures from the saved netCDF files (``nc_path`` and its raw companion) into ``out``."""
    plt = pyplot()
    ds = cn.load_dataset(nc_path)
    raw_path = nc_path.with_name(RAW_NAME)
    raw = cn.load_dataset(raw_path) if raw_path.exists() else None
    rs = cn.rescale_dataset(ds)
    collapse_path = nc_path.with_name(COLLAPSE_NAME)
    if collapse_path.exists():
        import xarray as xr

        with xr.open_dataset(collapse_path) as cd:
            cd = cd.load()
    else:  # an older file: measure again (re-solves for the arrival times)
        cd = cn.collapse_residual(ds).data
    x_max = float(cd["displacement_residual"].sel(norm="global", window="all").max())
    lams = [float(x) for x in ds.lam.values]
    written = []
    how = f"{ds.attrs.get('solver_method', '')}, rtol {ds.attrs.get('rtol', float('nan')):g}"

    # Fig. 1: the container itself
    chain = cn.scene_from_dataset(ds, lams[0]).chain
    fig = plot_chain(
        chain,
        title=(
            f"Fig. 1: the granular container drawn from the chain (radii to scale): "
            f"{chain.n_beads} steel beads, bead 1 struck at {V0} m/s; free ends"
        ),
    )
    a = fig.axes[0]
    r1 = float(chain.radius[0]) * 1e3
    a.annotate(
        "v0",
        xy=(-0.05 * r1, 0.0),
        xytext=(-3.2 * r1, 0.0),
        ha="right",
        va="center",
        fontsize=8,
        arrowprops={"arrowstyle": "->", "lw": 1.2},
    )
    a.set_xlim(left=-4.5 * r1)
    p = out / "fig1_container.png"
    save_figure(fig, p, dpi=130)
    written.append(p)

    # Fig. 2: bead 28, raw over the whole window and collapsed; residuals of x and v
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4), layout="constrained")
    src = raw if raw is not None else ds
    for lm in lams:
        t = PU.from_si(src.time_phys.sel(lam=lm).values, "time")
        x = PU.from_si(src.displacement.sel(lam=lm, bead=BEAD).values, "length")
        ax[0].plot(t, x, STYLES.get(lm, "-"), color=COLOURS.get(lm), label=_label(lm))
        ts = PU.from_si(rs.time_phys.sel(lam=lm).values, "time")
        xs = PU.from_si(rs.displacement.sel(lam=lm, bead=BEAD).values, "length")
        ax[1].plot(ts, xs, STYLES.get(lm, "-"), color=COLOURS.get(lm), label=_label(lm))
    t1 = PU.from_si(rs.time_phys.sel(lam=1.0).values, "time")
    for q, ls in (("displacement", "-"), ("velocity", "--")):
        ref = rs[q].sel(lam=1.0, bead=BEAD).values
        scale = float(np.nanmax(np.abs(rs[q].sel(lam=1.0).values)))
        for lm in lams[1:]:
            d = np.abs(rs[q].sel(lam=lm, bead=BEAD).values - ref) / scale
            ax[2].semilogy(t1, positive_part(d), ls, color=COLOURS.get(lm), lw=1, label=f"{q}, λ = {lm:g}")
    ax[0].set(
        xlabel=axis_label("t", "time"),
        ylabel=axis_label(f"x_{BEAD}", "length"),
        title=f"bead {BEAD}: raw displacement over the whole window",
    )
    ax[1].set(
        xlabel=axis_label("λ^(1/5) t", "time"),
        ylabel=axis_label(f"λ^(-4/5) x_{BEAD}", "length"),
        title=f"bead {BEAD}: rescaled by λ^(4/5), λ^(1/5): one curve",
    )
    top = max(float(np.nanmax(line.get_ydata())) for line in ax[2].get_lines())
    ax[2].set_ylim(top * 1e-7, top * 1e3)  # ahead of the wave the residual falls to 1e-270: not of interest
    ax[2].set(
        xlabel=axis_label("λ^(1/5) t", "time"),
        ylabel=axis_label("|rescaled - reference| / max |q|", None),
        title=f"bead {BEAD}: collapse residual, x and v",
    )
    ax[0].legend(fontsize=8, loc="upper left")
    ax[1].legend(fontsize=8, loc="upper left")
    ax[2].legend(fontsize=8, loc="upper left", ncol=2)
    fit = ""
    if "fit_amplitude" in ds.attrs:
        ea = max(ds.attrs["fit_amplitude_stderr"], ds.attrs.get("fit_amplitude_loo", 0.0))
        et = max(ds.attrs["fit_time_stderr"], ds.attrs.get("fit_time_loo", 0.0))
        fit = (
            f"; fitted exponents {ds.attrs['fit_amplitude']:.7f} ± {ea:.0e} and {ds.attrs['fit_time']:.7f} ± "
            f"{et:.0e} (theory 0.8, 0.2)"
        )
    fig.suptitle(
        f"the container struck at 0.2 m/s and λ × 0.2 m/s ({how}): displacement residual {x_max:.2e} of max |x|{fit}",
        fontsize="medium",
    )
    p = out / "fig2_bead28.png"
    save_figure(fig, p, dpi=120)
    written.append(p)

    # the collapse measures of every bead
    fig, ax = plt.subplots(1, len(lams) - 1, figsize=(6.5 * (len(lams) - 1), 4.2), layout="constrained", squeeze=False)
    for k, lm in enumerate(lams[1:]):
        plot_collapse_along_chain(cd, ax[0, k], lam=lm)
        ax[0, k].axvspan(20.5, 120.5, color="0.93", zorder=0)
        ax[0, k].text(
            70.5,
            0.98,
            "small beads",
            transform=ax[0, k].get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=8,
            color="0.4",
        )
    fig.suptitle(
        f"collapse of every bead ({how}): the residuals are the solver's, not a break of the law", fontsize="medium"
    )
    p = out / "collapse_all_beads.png"
    save_figure(fig, p, dpi=120)
    written.append(p)

    # space-time picture: velocity as colour, 0.2 and 1.6 m/s, raw (whole window) and rescaled
    pair = [lams[0], lams[-1]]
    bead = ds.bead.values
    fig, ax = plt.subplots(2, 2, figsize=(12, 8), sharey=True, layout="constrained")
    for row, (data, kind) in enumerate(((src, "raw"), (rs, "rescaled"))):
        vmax = max(float(np.nanmax(np.abs(data.velocity.sel(lam=lm).values))) for lm in pair)
        vmax = PU.from_si(0.25 * vmax, "velocity")
        for col, lm in enumerate(pair):
            t = PU.from_si(data.time_phys.sel(lam=lm).values, "time")
            v = PU.from_si(data.velocity.sel(lam=lm).values, "velocity")
            im = ax[row, col].pcolormesh(
                t, bead, v.T, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="nearest", rasterized=True
            )
            tl = "t" if kind == "raw" else "λ^(1/5) t"
            vl = "v" if kind == "raw" else "v / λ"
            what = (
                "the faster wave reaches the end sooner"
                if kind == "raw" and lm != 1.0
                else "on the 0.2 m/s clock"
                if kind == "rescaled"
                else "the reference"
            )
            ax[row, col].set(xlabel=axis_label(tl, "time"), title=f"{kind}: {_label(lm)}, {what}")
            if col == 0:
                ax[row, col].set_ylabel("bead")
            fig.colorbar(im, ax=ax[row, col], label=axis_label(vl, "velocity"), extend="both")
    fig.suptitle("the wave in the container: velocity of every bead (colour clipped at 25 % of the peak)")
    p = out / "spacetime.png"
    save_figure(fig, p, dpi=110)
    written.append(p)
    return written


def main(argv: list[str] | None = None) -> int:
    return study_main(__doc__, "self_similarity", run, make_figures, DEFAULTS, QUICK, argv,
                      quick_help="a fast, looser run (seconds)", docs_prefix="similarity_",
                      options=(("--n-out", "n_out", int, "output samples"),),
                      figures_from=lambda out, _numbers: (out / NC_NAME, out))


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
