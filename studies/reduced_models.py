"""Reduced models against the full chain: validity maps, and what each saves in time at what error.

- The binary-collision approximation (``method='bca'``) on tapered chains of 10 steel
  beads struck at 0.2 m/s, over the taper ratio q, struck at the small end (backward)
  and at the large end (forward).
- The linearised chain (``method='linear'``) on a uniform chain of 30 steel beads with a
  wall at the far end, over δ0/δ_dyn (the precompression's static overlap over the
  impact's dynamic overlap), for one sound traversal.

The full model is ``dp5`` at rtol 1e-10. Errors are ``max |x − x_full| / max |x_full|``
over the whole field; times are medians of warm runs, both models timed side by side in
this one process (:mod:`chainode.reduced.validity`).

Files (``--out``, default ``out/reduced_models``): ``validity_bca_backward.nc``,
``validity_bca_forward.nc``, ``validity_linear.nc`` (the maps), ``validity.png`` (drawn
from those files) and ``reduced_models.txt`` (the table printed). ``--quick`` runs a
coarser map in seconds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import xarray as xr
from _shared import add_docs_option, check_docs_option, docs_copy, pyplot, write_summary

import chainode as cn
from chainode.files import write_text
from chainode.plotting import save_figure
from chainode.reduced import valid_range

DEFAULTS = {"tapers": (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7), "ratios": (0.03, 0.1, 0.3, 1, 3, 10, 30, 100, 300),
            "n_out": 1001, "repeats": 9, "n_bca": 10, "n_linear": 30}
QUICK = {"tapers": (0.0, 0.3, 0.6), "ratios": (0.1, 10.0, 300.0), "n_out": 201, "repeats": 1, "n_bca": 8,
         "n_linear": 12}


def run(out: Path, *, tapers, ratios, n_out, repeats, n_bca, n_linear) -> list[Path]:
    maps = {
        "bca_backward": cn.bca_validity(tapers, n_beads=n_bca, direction="backward", n_out=n_out, repeats=repeats),
        "bca_forward": cn.bca_validity(tapers, n_beads=n_bca, direction="forward", n_out=n_out, repeats=repeats),
        "linear": cn.linear_validity(ratios, n_beads=n_linear, n_out=n_out, repeats=repeats),
    }
    paths = []
    for name, ds in maps.items():
        paths.append(write_summary(ds, out / f"validity_{name}.nc"))
    return paths


def report(paths: list[Path], out: Path) -> str:
    lines = ["model          parameter        value     error      t_full (s)  t_reduced (s)  speed-up"]
    for path in paths:
        with xr.open_dataset(path) as ds:
            ds = ds.load()
        par = ds.attrs["parameter"]
        name = Path(path).stem.replace("validity_", "")
        for i in range(ds.sizes[par]):
            err = float(ds[ds.attrs["criterion"]][i])
            lines.append(f"{name:14s} {par:14s} {float(ds[par][i]):9.3g} {err:10.3e} {float(ds.time_full[i]):11.3e} "
                         f"{float(ds.time_reduced[i]):14.3e} {float(ds.speedup[i]):9.3g}")
        lo, hi = valid_range(ds)
        tol = ds.attrs["tolerance"]
        where = f"{par} {lo:g} .. {hi:g}" if np.isfinite(lo) else "nowhere in the map"
        lines.append(f"  -> within {tol:.0%}: {where}; median speed-up there "
                     f"{ds.attrs['speedup_where_valid']:.3g}x")
    text = "\n".join(lines)
    write_text(out / "reduced_models.txt", text + "\n")
    return text


def draw(paths: list[Path], out: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), layout="constrained")
    for path in paths:
        with xr.open_dataset(path) as ds:
            ds = ds.load()
        par = ds.attrs["parameter"]
        ax = axes[0] if ds.attrs["model"] == "bca" else axes[1]
        label = f"{ds.attrs['model']} ({ds.attrs.get('direction', 'precompressed')})"
        ax.semilogy(ds[par], ds[ds.attrs["criterion"]], "o-", label=label)
        tw = ax.twinx() if not hasattr(ax, "_twin") else ax._twin
        ax._twin = tw
        tw.semilogy(ds[par], ds.speedup, "s:", ms=3, color=ax.lines[-1].get_color(), alpha=0.6)
        tw.set_ylabel("speed-up over the full solve (dotted)")
    for ax, xl in zip(axes, ("taper ratio q", "δ0 / δ_dyn")):
        ax.axhline(0.01, color="r", lw=0.8, ls="--", label="1 %")
        ax.set(xlabel=xl, ylabel="max |x − x_full| / max |x_full|")
        ax.legend(fontsize=8)
    axes[1].set_xscale("log")
    axes[0].set_title("binary-collision approximation, tapered chains")
    axes[1].set_title("linearised chain, precompressed uniform chain")
    return save_figure(fig, out / "validity.png", dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a coarse map in seconds")
    ap.add_argument("--out", default="out/reduced_models", help="output folder (default out/reduced_models)")
    add_docs_option(ap, "reduced_")
    args = ap.parse_args(argv)
    check_docs_option(ap, args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = run(out, **(QUICK if args.quick else DEFAULTS))
    print(report(paths, out))
    figure = draw(paths, out)
    print(f"wrote {', '.join(p.name for p in paths)}, validity.png and reduced_models.txt to {out}")
    docs_copy(args, [figure], "reduced_")            # docs/_static/reduced_validity.png
    docs_copy(args, [out / "reduced_models.txt"], "")  # the table the page includes
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
