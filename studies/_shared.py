"""What several studies share: the paper's reference scene, the summary writer, matplotlib, the numpy baseline.

Not a study itself (``chainode study`` lists no file whose name starts with ``_``): the
scripts of this folder import it as a sibling module (a script's folder is the first
entry of its import path).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import chainode as cn
from chainode import kernel
from chainode.encoding import global_attrs, write_netcdf
from chainode.plotting import pyplot

__all__ = ["PU", "V0", "BEAD", "T_END", "write_summary", "pyplot", "numpy_rhs_factory", "check_numpy_rhs",
           "study_main", "save_whole_window_runs", "load_average", "copy_to_docs", "add_docs_option",
           "check_docs_option", "docs_copy"]

PU = cn.PROGRAM_UNITS
#: The reference impact velocity of the paper's container, m s-1.
V0 = 0.2
#: The bead of the paper's Fig. 2 (1-based: the 8th small bead).
BEAD = 28
#: End of the window, in program time units: one traverse and the first reflection
#: (the container's dynamics amplify perturbations strongly after t ≈ 1.5).
T_END = 2.0


def load_average() -> str:
    """The machine's load average, for the benchmarks' printed reports (timings on a shared machine)."""
    try:
        a, b, c = os.getloadavg()
    except OSError:
        return "load average unavailable"
    return f"load average {a:.2f} {b:.2f} {c:.2f} (1, 5, 15 min) on {os.cpu_count()} cores"


def write_summary(ds, path: Path) -> Path:
    """Write a small summary dataset (not a run dataset) to netCDF atomically, with the package's encoder.

    Adds the CF global attributes and the software versions; float coordinates get no
    fill value (CF forbids one on coordinates).
    """
    ds = ds.copy()
    ds.attrs = {**global_attrs(title=str(ds.attrs.get("title", "chainode study summary")),
                               source=f"chainode {cn.__version__} studies", history="written by chainode studies",
                               comment=str(ds.attrs.get("comment", "a summary of a chainode study"))),
                **ds.attrs}
    return write_netcdf(ds, path)


DOCS_STATIC = Path(__file__).resolve().parent.parent / "docs" / "_static"


def copy_to_docs(paths, prefix: str) -> list[Path]:
    """Copy a study's figures to ``docs/_static/<prefix><name>``: the docs show the figures of this run."""
    import shutil

    DOCS_STATIC.mkdir(parents=True, exist_ok=True)
    out = []
    for p in paths:
        target = DOCS_STATIC / f"{prefix}{Path(p).name}"
        shutil.copyfile(p, target)
        out.append(target)
    return out


def add_docs_option(ap, prefix: str) -> None:
    """The ``--docs`` option of a study whose figures the documentation shows (as ``docs/_static/<prefix>*``)."""
    ap.add_argument("--docs", action="store_true",
                    help=f"copy the figures of a full run to docs/_static/{prefix}*")


def check_docs_option(ap, args) -> None:
    """Refuse ``--docs`` with ``--quick``: the documentation shows the full run."""
    if getattr(args, "docs", False) and getattr(args, "quick", False):
        ap.error("--docs: the documentation shows the full run; drop --quick")


def docs_copy(args, paths, prefix: str) -> list[Path]:
    """With ``--docs``, copy ``paths`` to the documentation (:func:`copy_to_docs`) and say where."""
    if not getattr(args, "docs", False):
        return []
    copied = copy_to_docs(paths, prefix)
    for p in copied:
        print(f"  copied to {p}")
    return copied


def study_main(doc: str, name: str, run, make_figures, defaults: dict, quick: dict, argv=None, *,
               quick_help: str = "a fast, looser run", docs_prefix: str | None = None,
               options: tuple = (), workers: bool = False, figures_from=None) -> int:
    """The command line of a study: ``--out``, ``--quick``, ``--method``, ``--rtol``; run, then draw from the file.

    ``run(out, **config)`` returns the netCDF path; ``make_figures(path, out)`` the figures drawn from it
    (``figures_from(out, result)`` gives other arguments for ``make_figures`` when ``run`` returns
    something else). ``options`` adds settings of the configuration to the command line, as
    ``(flag, key, type, help)`` (e.g. ``("--n-out", "n_out", int, "output samples")``); ``workers``
    adds ``--workers N``, which passes ``executor=`` a pool of ``N`` processes to ``run``. With
    ``docs_prefix``, ``--docs`` also copies the figures of a full run to the documentation
    (:func:`copy_to_docs`).
    """
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path(f"out/{name}"), help=f"output folder (default out/{name})")
    ap.add_argument("--quick", action="store_true", help=quick_help)
    ap.add_argument("--method", default=None, help=f"integration method (default {defaults['method']}; "
                    f"available: {', '.join(cn.available_methods())})")
    settings = [("--rtol", "rtol", float, "relative tolerance"), *options]
    for flag, key, kind, text in settings:
        ap.add_argument(flag, dest=key, type=kind, default=None,
                        help=f"{text} (default {defaults[key]:g}, quick {quick[key]:g})")
    if workers:
        ap.add_argument("--workers", type=int, default=1, help="processes for the solves (default 1)")
    if docs_prefix is not None:
        add_docs_option(ap, docs_prefix)
    args = ap.parse_args(argv)
    check_docs_option(ap, args)
    if workers and args.workers < 1:
        ap.error(f"--workers: expected a whole number >= 1, got {args.workers}")
    cfg = dict(quick if args.quick else defaults)
    for key in ("method", *(key for _, key, _, _ in settings)):
        if getattr(args, key) is not None:
            cfg[key] = getattr(args, key)
    if workers and args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers) as ex:
            result = run(args.out, executor=ex, **cfg)
    else:
        result = run(args.out, **cfg)
    figures = list(make_figures(*(figures_from(args.out, result) if figures_from else (result, args.out))))
    for p in figures:
        print(f"  wrote {p}")
    docs_copy(args, figures, docs_prefix or "")
    return 0


def save_whole_window_runs(scene: cn.Scene, lams, path: Path, *, method: str, rtol: float, attrs: dict) -> Path:
    """The runs at ``lam`` × the scene's impact velocity over its whole window, on its own output grid, saved.

    The raw picture of a λ-sweep: on the scaled grid of :func:`chainode.lambda_sweep` the run at
    ``λ`` stops at ``t_end / λ^((p−1)/(p+1))``. One absolute tolerance (the scene's default at
    ``rtol``) for every run, as in the sweep.
    """
    atol = cn.solvers.resolve_atol(scene, rtol, None)
    runs = [cn.solve(scene.with_(impact_velocity=scene.impact_velocity * lm), method=method, rtol=rtol, atol=atol)
            for lm in lams]
    return cn.save_dataset(cn.to_dataset(runs, lam=[float(x) for x in lams], attrs=attrs), path, overwrite=True)


def numpy_rhs_factory(chain: cn.Chain):
    """The baseline: the chain's equations written the way a user script would, in numpy.

    State ``[x_1..x_M, v_1..v_M]`` (not chainode's interleaved one); free ends, no
    precompression (the reference scene). Checked against :func:`chainode.kernel.rhs` below.
    """
    m, k, p = chain.mass, chain.k, chain.p
    M = chain.n_beads

    def f(t, y):
        x, v = y[:M], y[M:]
        delta = x[:-1] - x[1:]
        force = k * np.maximum(delta, 0.0) ** p
        acc = np.zeros(M)
        acc[:-1] -= force
        acc[1:] += force
        return np.concatenate([v, acc / m])

    return f


def check_numpy_rhs(chain: cn.Chain, f) -> float:
    """Largest relative difference between the numpy RHS and the kernel at a random state."""
    M = chain.n_beads
    rng = np.random.default_rng(0)
    y = np.zeros(2 * M)
    y[0::2] = rng.normal(scale=1e-7, size=M)
    y[1::2] = rng.normal(scale=0.1, size=M)
    ref = np.empty(2 * M)
    kernel.rhs(y, ref, chain.kernel_params())
    got = f(0.0, np.concatenate([y[0::2], y[1::2]]))
    ref_split = np.concatenate([ref[0::2], ref[1::2]])
    return float(np.max(np.abs(got - ref_split)) / np.max(np.abs(ref_split)))
