"""The self-similarity exponents for general contact laws, fitted against theory.

For ``f = k δ^p`` the law ``X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0)`` predicts
both exponents. Here they are fitted, for p = 1.25, 1.5, 2, 2.5, 3, from uniform chains
of 4 mm steel beads struck at 0.2 m/s × λ, λ = 1, 2, 4, 8, by minimising the collapse
residual (:func:`chainode.fit_exponents`).

The fit is blind to the theory: every run covers the same physical window on the same
uniform grid (so no sample of one run maps onto a sample of another), and the runs are
compared through cubic Hermite interpolation of displacement and velocity.

Contact constants: for p ≠ 1.5 Hertz theory gives none; ``k_p = k_H · δ_ref^(1.5 − p)``
(``k_H`` the Hertz constant of two 4 mm steel beads, ``δ_ref = 1 µm``) makes a p-contact
carry the Hertz force at 1 µm, so overlaps stay physically sized (about 1–3 µm).

Files (``--out``, default ``out/exponents``): ``exponents_p<p>.nc`` (the runs),
``exponents.nc`` (the table), ``exponents.png`` (drawn from the table) and
``exponents.txt`` (the table as text). ``--quick`` runs in seconds.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from _shared import pyplot, study_main, write_summary

import chainode as cn
from chainode.files import write_text
from chainode.plotting import axis_label, positive_part, save_figure

P_VALUES = (1.25, 1.5, 2.0, 2.5, 3.0)
V0 = 0.2
#: Overlap at which every contact law carries the force of the Hertz contact, m.
DELTA_REF = 1e-6
RADIUS = 4e-3

DEFAULTS = {
    "method": "RK45",
    "rtol": 1e-12,
    "n_beads": 30,
    "n_out": 2001,
    "lams": (1.0, 2.0, 4.0, 8.0),
    "p_values": P_VALUES,
}
QUICK = {"method": "RK45", "rtol": 1e-9, "n_beads": 12, "n_out": 401, "lams": (1.0, 2.0, 8.0), "p_values": (1.5, 2.5)}


def contact_constant(p: float) -> float:
    """``k_p = k_H δ_ref^(1.5 − p)``, in N m-p."""
    return cn.hertz_constant(RADIUS, RADIUS, cn.STEEL) * DELTA_REF ** (1.5 - p)


def window(chain: cn.Chain) -> float:
    """A time window (s): 1.2 times the wave's arrival at the last bead at V0 (a coarse solve)."""
    pre = cn.solve(cn.Scene(chain, impact_velocity=V0, t_end=5e-3, n_out=2001), method="RK45", rtol=1e-6)
    return 1.2 * pre.arrival_time(chain.n_beads)


def run(
    out: Path, *, method: str, rtol: float, n_beads: int, n_out: int, lams, p_values, verbose: bool = True
) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    if verbose:
        print(
            f"chainode: self-similarity exponents for f = k delta^p ({n_beads} steel beads of {RADIUS * 1e3:g} mm, "
            f"v0 = {V0} m/s x lam = {', '.join(f'{x:g}' for x in lams)}; {method}, rtol {rtol:g})"
        )
        print(
            "     p   k (N m^-p)   amplitude fit     2/(p+1)      diff     LOO      time fit    (p-1)/(p+1)"
            "     diff     LOO    interp"
        )
    for p in p_values:
        k = contact_constant(p)
        chain = cn.Chain.uniform(n_beads, radius=RADIUS, p=p, k=k)
        T = window(chain)
        t0 = time.perf_counter()
        runs = [
            cn.solve(cn.Scene(chain, impact_velocity=V0 * lm, t_end=T, n_out=n_out), method=method, rtol=rtol)
            for lm in lams
        ]
        fit = cn.fit_exponents(list(zip(lams, runs)))
        wall = time.perf_counter() - t0
        e = cn.scaling_exponents(p)
        ds = cn.to_dataset(
            runs,
            lam=list(lams),
            attrs={
                "title": f"Uniform chain, f = k delta^{p:g}: runs for the exponent fit",
                "comment": f"k = {k:.6g} N m-{p:g}: the Hertz force at {DELTA_REF:g} m overlap. Same physical window "
                "for every run (time_mapping physical): the fit interpolates.",
                "references": "chainode studies/exponents.py",
                "fit_amplitude": fit.amplitude,
                "fit_time": fit.time,
            },
        )
        cn.save_dataset(ds, out / f"exponents_p{p:g}.nc", overwrite=True)
        row = {
            "p": p,
            "k": k,
            "amplitude": fit.amplitude,
            "amplitude_theory": e.amplitude,
            "amplitude_stderr": fit.amplitude_stderr,
            "amplitude_loo": fit.amplitude_loo,
            "time": fit.time,
            "time_theory": e.time,
            "time_stderr": fit.time_stderr,
            "time_loo": fit.time_loo,
            "interpolation_error": fit.interpolation_error,
            "residual_rms": fit.residual_rms,
            "wall_time": wall,
            "max_energy_error": max(r.energy_error for r in runs),
        }
        rows.append(row)
        if verbose:
            print(
                f"  {p:4g}  {k:10.4g}  {fit.amplitude:.10f}  {e.amplitude:.10f}  {fit.amplitude_error:+.1e}  "
                f"{fit.amplitude_loo:.0e}  {fit.time:.10f}  {e.time:.10f}  {fit.time_error:+.1e}  "
                f"{fit.time_loo:.0e}  {fit.interpolation_error:.0e}"
            )
    import xarray as xr

    pv = np.array([r["p"] for r in rows])
    units = {"k": "N m-p", "wall_time": "s"}
    ds = xr.Dataset(
        {
            name: (
                ("p",),
                np.array([r[name] for r in rows]),
                {"long_name": name.replace("_", " "), "units": units.get(name, "1")},
            )
            for name in rows[0]
            if name != "p"
        },
        coords={"p": ("p", pv, {"long_name": "contact exponent p", "units": "1"})},
        attrs={
            "title": "Self-similarity exponents fitted against theory",
            "comment": f"{n_beads} beads, lam = {list(lams)}, {method} rtol {rtol:g}, {n_out} samples",
            "references": "chainode studies/exponents.py",
            "solver_method": method,
            "rtol": float(rtol),
        },
    )
    write_summary(ds, out / "exponents.nc")
    lines = ["p\tk (N m-p)\tamplitude\t2/(p+1)\ttime\t(p-1)/(p+1)\tamplitude LOO\ttime LOO"]
    lines += [
        f"{r['p']:g}\t{r['k']:.6g}\t{r['amplitude']:.10f}\t{r['amplitude_theory']:.10f}\t"
        f"{r['time']:.10f}\t{r['time_theory']:.10f}\t{r['amplitude_loo']:.2e}\t{r['time_loo']:.2e}"
        for r in rows
    ]
    write_text(out / "exponents.txt", "\n".join(lines) + "\n")
    if verbose:
        worst = max(max(abs(r["amplitude"] - r["amplitude_theory"]), abs(r["time"] - r["time_theory"])) for r in rows)
        print(f"  largest |fit - theory| over every p and both exponents: {worst:.2e}")
        print(f"  wrote {out / 'exponents.nc'}, {out / 'exponents.txt'} and exponents_p*.nc")
    return rows


def make_figures(nc_path: Path, out: Path) -> list[Path]:
    """Draw ``exponents.png`` from the table ``nc_path``."""
    import xarray as xr

    plt = pyplot()
    with xr.open_dataset(nc_path) as ds:
        ds = ds.load()
    pp = np.linspace(1.05, 3.2, 200)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained")
    ax[0].plot(pp, 2 / (pp + 1), "k-", lw=1, label="theory: 2/(p+1)")
    ax[0].plot(pp, (pp - 1) / (pp + 1), "k--", lw=1, label="theory: (p−1)/(p+1)")
    for k, marker, colour in (("amplitude", "o", "tab:blue"), ("time", "s", "tab:red")):
        err = np.fmax(ds[f"{k}_stderr"].values, np.nan_to_num(ds[f"{k}_loo"].values))
        ax[0].errorbar(
            ds.p,
            ds[k],
            yerr=err,
            fmt=marker,
            color=colour,
            capsize=3,
            label=f"fitted {k} exponent (± its error, far below the marker size)",
        )
    ax[0].set(
        xlabel=axis_label("contact exponent p", None),
        ylabel=axis_label("exponent", None),
        title="fitted exponents of X(t; λv0) = λ^a X(λ^b t; v0) against theory",
    )
    ax[0].legend(fontsize=8, loc="upper right")
    ax[1].semilogy(
        ds.p, positive_part(np.abs(ds.amplitude - ds.amplitude_theory)), "o-", color="tab:blue", label="|a − 2/(p+1)|"
    )
    ax[1].semilogy(
        ds.p, positive_part(np.abs(ds.time - ds.time_theory)), "s-", color="tab:red", label="|b − (p−1)/(p+1)|"
    )
    ax[1].semilogy(
        ds.p, positive_part(ds.amplitude_loo), "o:", color="tab:blue", alpha=0.5, label="a: leave-one-λ-out error"
    )
    ax[1].semilogy(ds.p, positive_part(ds.time_loo), "s:", color="tab:red", alpha=0.5, label="b: leave-one-λ-out error")
    ax[1].axhline(1e-5, color="0.6", lw=0.8, label="the test's bound, 1e-5")
    ax[1].set(
        xlabel=axis_label("contact exponent p", None),
        ylabel=axis_label("deviation from theory", None),
        title=f"fitted − theory, and the fit's own error ({ds.attrs.get('solver_method', '')}, "
        f"rtol {ds.attrs.get('rtol', float('nan')):g})",
    )
    ax[1].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    p = out / "exponents.png"
    save_figure(fig, p, dpi=110)
    return [p]


def main(argv: list[str] | None = None) -> int:
    return study_main(__doc__, "exponents", run, make_figures, DEFAULTS, QUICK, argv,
                      quick_help="a fast, looser run (seconds)", docs_prefix="similarity_",
                      figures_from=lambda out, _rows: (out / "exponents.nc", out))


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
