"""The ``chainode`` command."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path
from typing import NoReturn

from .solvers.registry import DEFAULT_METHOD

__all__ = ["main", "run", "build_parser", "studies_dir", "available_studies", "MAX_CONTAINER_T_END"]

#: Longest ``chainode container --t-end``, in s: about 1000 program time units, some 700 traverses
#: of the wave and far past the container's predictability horizon (t ≈ 1.5 program units). A
#: larger value is almost surely a time meant in program units or ms.
MAX_CONTAINER_T_END = 1.0


def _refuse_overwrite(path: Path, overwrite: bool, what: str) -> None:
    """The command line's refusal to replace a file: it names ``--overwrite``."""
    from .errors import InputError

    if path.exists() and not overwrite:
        raise InputError(f"--overwrite: {str(path)!r} already exists; pass --overwrite to replace the {what}")


def _container(args: argparse.Namespace) -> int:
    import numpy as np

    from . import PROGRAM_UNITS as PU
    from . import Chain, Scene, solve
    from .errors import InputError

    if not args.t_end > 0 or args.t_end > MAX_CONTAINER_T_END:
        raise InputError(f"--t-end: expected an end time in s (SI, as t_end in TOML files) in (0, "
                         f"{MAX_CONTAINER_T_END:g}], got {args.t_end:g}; 2 program time units are "
                         f"{PU.to_si(2.0, 'time'):.5g} s, i.e. --t-end {PU.to_si(2.0, 'time'):.5g}")
    options = {"background_damping": "--background-damping", "gap": "--gap", "impact_velocity": "--impact-velocity",
               "t_end": "--t-end", "n_out": "--n-out", "method": "--method", "rtol": "--rtol"}
    try:
        chain = Chain.container(law=_law_option(args.law), background_damping=args.background_damping, gap=args.gap)
        scene = Scene(chain, impact_velocity=args.impact_velocity, t_end=args.t_end, n_out=args.n_out)
        traj = solve(scene, method=args.method, rtol=args.rtol)
    except InputError as e:                      # name the option, as the command line calls it
        option = options.get(e.argument)
        if option is None:
            raise
        raise e.about(option) from None
    from .run_config import arrival_text

    s = traj.stats
    x28 = PU.from_si(np.nanmax(np.abs(traj.bead_series(28))), "length")
    print("chainode: the granular container (20 x 4 mm, 100 x 2 mm, 20 x 4 mm steel beads)")
    v = args.impact_velocity
    print(f"  impact velocity      {v:g} m/s = {PU.from_si(v, 'velocity'):.4g} program units")
    print(f"  method               {s.method} (rtol {args.rtol:g}): {s.nsteps} steps, "
          f"{s.nrhs} RHS calls, {s.wall_time:.3f} s")
    if traj.dissipated is None:
        print(f"  energy drift         {traj.energy_error:.3e} (relative, max over {traj.time.size} output times)")
    else:
        print(f"  dissipated           {traj.dissipated[-1] / traj.energy[0]:.4f} of the impact energy by t_end "
              f"({', '.join(chain.law_names)}, background damping {args.background_damping:g} kg/s)")
        print(f"  energy balance       {traj.energy_error:.3e} (max |E + W - E0| / E0 over {traj.time.size} output "
              "times)")
    print(f"  wave {arrival_text(traj, 28, ms=True)}")
    print(f"  wave {arrival_text(traj, 140, ms=True)}")
    print(f"  max |x| of bead 28   {x28:.4g} program length units")
    return 0


def _law_option(text: str | None):
    """``--law``: a law's name or an inline TOML table ``{name = ..., <constant> = ...}``, checked."""
    import tomllib

    from .errors import InputError
    from .params import check_law

    if text is None:
        return None
    spec = text
    if text.lstrip().startswith("{"):
        try:
            spec = tomllib.loads(f"law = {text}")["law"]
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"--law: not an inline TOML table ({exc}); write e.g. "
                             "--law '{name = \"viscoelastic\", damping_time = 1e-7}'") from None
    check_law("--law", spec)
    return spec


def _waves(args: argparse.Namespace) -> int:
    import numpy as np

    from . import PROGRAM_UNITS as PU
    from .encoding import write_netcdf
    from .errors import InputError
    from .netcdf import load_dataset
    from .waves import wave_report

    ds = load_dataset(args.file)
    if args.lam is not None:
        lams = np.atleast_1d(ds["lam"].values)
        hit = np.flatnonzero(np.isclose(lams, args.lam, rtol=1e-12, atol=0.0))
        if hit.size == 0:
            raise InputError(f"--lam: no run at lam = {args.lam!r}; the file has {lams.tolist()}")
        ds = ds.isel(lam=[int(hit[0])])
    rep = wave_report(ds)
    ms = 1e3
    print(f"chainode waves: {args.file} ({rep.sizes['lam']} run(s), method {ds.attrs.get('solver_method')}, "
          f"rtol {ds.attrs.get('rtol')}); times event-located, independent of the output grid")
    for j in range(rep.sizes["lam"]):
        r = rep.isel(lam=j)
        print(f"  lam = {float(r.lam):g}")
        beads = r.bead.values
        pick = sorted({int(beads[0]), *[int(c) for c in r.interface.values if np.isfinite(r.interface_passage_end
                       .sel(interface=c))], int(beads[-1])})
        for b in pick:
            t = float(r.arrival_time.sel(bead=b))
            tp = float(r.peak_velocity_time.sel(bead=b))
            if not np.isfinite(t):          # the wave has not come this far by the end of the run
                print(f"    bead {b:>5}: not reached by the end of the run")
                continue
            print(f"    bead {b:>5}: arrival {t * ms:10.5f} ms ({PU.from_si(t, 'time'):.5f} pu), peak velocity "
                  f"{float(r.peak_velocity.sel(bead=b)):.5g} m/s at {tp * ms:.5f} ms")
        if "wave_speed" in r:
            print(f"    solitary wave on beads {rep.attrs.get('wave_stretch', '?')}: "
                  f"speed {float(r.wave_speed):.5g} m/s, "
                  f"v_m {float(r.wave_peak_velocity):.5g} m/s, F_m {float(r.wave_peak_force):.5g} N, "
                  f"FWHM {float(r.wave_width_beads):.3f} beads")
            print(f"    Nesterenko at that v_m: speed {float(r.wave_nesterenko_speed):.5g} m/s "
                  f"({100 * float(r.wave_speed_difference):+.3f} %), F_m {float(r.wave_nesterenko_force):.5g} N "
                  f"({100 * float(r.wave_force_difference):+.2f} %), FWHM "
                  f"({100 * float(r.wave_width_difference):+.2f} %)")
        fr = ", ".join(f"{s} {100 * float(v):.2f} %"
                       for s, v in zip(r.section.values, r.section_energy_fraction.values))
        print(f"    energy at t_end: {fr}")
        for c in r.interface.values:
            if not np.isfinite(float(r.interface_energy_transmitted.sel(interface=c))):
                continue
            print(f"    interface {int(c)}/{int(c) + 1}: energy transmitted "
                  f"{100 * float(r.interface_energy_transmitted.sel(interface=c)):.2f} %, reflected "
                  f"{100 * float(r.interface_energy_reflected.sel(interface=c)):.2f} %; momentum "
                  f"{100 * float(r.interface_momentum_transmitted.sel(interface=c)):.2f} % / "
                  f"{100 * float(r.interface_momentum_reflected.sel(interface=c)):.2f} %")
    if args.out:
        rep.attrs.update({"title": "chainode wave diagnostics", "source": str(args.file)})
        write_netcdf(rep, args.out, overwrite=args.overwrite)
        print(f"  written: {args.out}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from .dataset import describe_dataset
    from .netcdf import load_dataset

    if Path(args.file).is_dir():
        from .sweeps import describe_sweep, open_sweep

        print(describe_sweep(open_sweep(args.file, partial=True), name=args.file))
        return 0
    print(describe_dataset(load_dataset(args.file), name=args.file))
    return 0


def _validate(args: argparse.Namespace) -> int:
    from .netcdf import load_dataset

    if Path(args.file).is_dir():
        from .sweeps import open_sweep

        ds = open_sweep(args.file)
        print(f"{args.file}: complete chainode sweep ({ds.attrs['n_blocks_present']} blocks, "
              f"{ds.sizes['point']} points: {_outcomes(ds)})")
        return 0
    ds = load_dataset(args.file)
    print(f"{args.file}: valid chainode dataset (schema {ds.attrs['chainode_schema_version']}, "
          f"{ds.sizes['lam']} run(s): {_outcomes(ds)})")
    return 0


def _outcomes(ds) -> str:
    """'n succeeded, n suspect, n failed': a suspect run (a self-check failed) is not counted as a success."""
    import numpy as np

    ok = np.asarray(ds["success"].values, dtype=bool)
    suspect = np.asarray(ds["suspect"].values, dtype=bool) & ok if "suspect" in ds else np.zeros_like(ok)
    text = f"{int((ok & ~suspect).sum())} succeeded, {int(suspect.sum())} suspect, {int((~ok).sum())} failed"
    if suspect.any():
        text += (" (suspect: the solver reported success but a self-check failed: the energy balance, an error "
                 "estimate or the contact law's range of validity; see solver_extra)")
    return text


def _sweep(args: argparse.Namespace) -> int:
    from .errors import InputError
    from .sweeps import run_sweep_command

    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"--out: {args.out!r} is a file; give the folder of the sweep (a new one, or the "
                         "folder of the sweep to resume)")

    return run_sweep_command(args.config, args.out, scheduler=args.scheduler, local_dask=args.local_dask,
                             workers=args.workers, progress=args.progress, use_symmetry=args.symmetry,
                             verify=args.verify, complevel=args.complevel)


def _run(args: argparse.Namespace) -> int:
    from .run_config import load_run_config, run_from_config, summary

    cfg = load_run_config(args.config)
    target = args.out if args.out is not None else cfg.output
    if target is not None and not cfg.overwrite:            # before the solve, not after it
        _refuse_overwrite(Path(target), args.overwrite, "dataset (or set overwrite = true in [output])")
    result = run_from_config(cfg, args.out, overwrite=True if args.overwrite else None)
    print(summary(result, cfg))
    s = result.trajectory.stats
    if not s.success:
        print(f"chainode: error: {s.method}: {s.message} (status {s.status}); the partial run was written to "
              f"{result.path}", file=sys.stderr)
        return 1
    if s.suspect:
        print(f"chainode: error: {s.method}: the result is suspect: the solver reported success but "
              f"{result.trajectory.suspect_reason}. The run was written to {result.path} with suspect = 1",
              file=sys.stderr)
        return 1
    return 0


def studies_dir() -> Path:
    """The ``studies/`` folder of the source checkout the package runs from.

    Raises
    ------
    InputError
        If there is none (the package was installed from a wheel, not a checkout).
    """
    from .errors import InputError

    d = Path(__file__).resolve().parent.parent / "studies"
    if not d.is_dir():
        raise InputError(f"study: no studies/ folder next to the package (looked for {d}); the studies ship with "
                         "the source checkout: clone it and 'pip install -e .'")
    return d


def available_studies() -> dict[str, tuple[Path, str]]:
    """Study name -> (script, first line of its docstring), for every script in ``studies/``."""
    import ast

    out = {}
    for script in sorted(studies_dir().glob("*.py")):
        if script.name.startswith("_"):
            continue
        try:
            doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
        except (SyntaxError, UnicodeDecodeError, OSError):
            doc = ""
        out[script.stem] = (script, doc.strip().splitlines()[0] if doc.strip() else "")
    return out


def _study(args: argparse.Namespace) -> int:
    import subprocess

    from .errors import InputError

    studies = available_studies()
    if args.list or args.name is None:
        width = max(map(len, studies), default=0)
        print(f"studies in {studies_dir()} (chainode study NAME [args...]; NAME --help for a study's options):")
        for name, (_, doc) in studies.items():
            print(f"  {name:<{width}}  {doc}")
        return 0
    name = args.name.replace("-", "_").removesuffix(".py")
    if name not in studies:
        raise InputError(f"study: unknown study {args.name!r}; available: {', '.join(studies)}")
    proc = subprocess.run([sys.executable, str(studies[name][0]), *args.args], check=False)
    return proc.returncode


def _plot(args: argparse.Namespace) -> int:
    from .netcdf import load_dataset
    from .plotting import default_bead, plot_dataset

    if Path(args.file).is_dir():  # a sweep over lam alone, as a dataset of runs
        from .sweeps import lam_dataset

        ds = lam_dataset(args.file)
    else:
        ds = load_dataset(args.file)
    bead = default_bead(ds) if args.bead is None else args.bead
    out = Path(args.out) if args.out is not None else Path(args.file).with_suffix(".png")
    from .plotting import check_figure_path

    check_figure_path(out, "--out")
    _refuse_overwrite(out, args.overwrite, "figure")
    fig = plot_dataset(ds, bead, out, lam=args.lam)
    import matplotlib.pyplot as plt

    plt.close(fig)
    print(f"{out}: bead {bead} for lam = {', '.join(f'{v:g}' for v in ds['lam'].values)}, and a space-time picture")
    return 0


class _HelpFormatter(argparse.HelpFormatter):
    """Wrap descriptions and epilogs by paragraph; keep paragraphs with indented lines (examples) as they are."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        import textwrap

        out = []
        for para in text.strip("\n").split("\n\n"):
            lines = para.splitlines()
            if any(line.startswith("  ") for line in lines):
                out.append("\n".join(indent + line for line in lines))
            else:
                out.append(textwrap.fill(" ".join(para.split()), width, initial_indent=indent,
                                         subsequent_indent=indent))
        return "\n\n".join(out)


_EPILOG = """\
examples:
  chainode container --method dp5 --rtol 1e-9       the paper's scene, summarised
  chainode run studies/run_container.toml           one scene from a config -> netCDF
  chainode plot out/run_container.nc --bead 28      a figure from a saved dataset
  chainode info out/run_container.nc                what a netCDF file holds
  chainode sweep studies/sweep_container_lambda.toml --out results/lam
  chainode study self_similarity --quick            a study script, arguments passed on
  chainode study --list                             the studies available

exit status: 0 success, 1 a chainode error or a failed or suspect run (the message is on
stderr), 2 a usage error, 130 interrupted (Ctrl-C).
"""


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="chainode", description="Numerical studies of granular chains.",
                                epilog=_EPILOG, formatter_class=_HelpFormatter)
    p.add_argument("--version", action="version", version=f"chainode {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    raw = _HelpFormatter
    c = sub.add_parser("container", help="solve the paper's granular container and print a summary",
                       description="The paper's granular container (20 x 4 mm, 100 x 2 mm, 20 x 4 mm steel beads, "
                                   "free ends), bead 1 struck at --impact-velocity: solver statistics, energy drift "
                                   "and when the wave reaches beads 28 and 140.",
                       epilog="examples:\n  chainode container\n  chainode container --method dp5 --rtol 1e-9\n"
                              "  chainode container --impact-velocity 1.6 --t-end 1.3335e-3\n"
                              "  chainode container --law '{name = \"viscoelastic\", damping_time = 1e-7}'\n"
                              "  chainode container --background-damping 0.01 --gap 1e-7", formatter_class=raw)
    c.add_argument("--impact-velocity", "--velocity", dest="impact_velocity", type=float, default=0.2,
                   help="impact velocity of bead 1, m/s (default 0.2; --velocity is the old spelling)")
    c.add_argument("--t-end", type=float, default=2.0204e-3,
                   help="end time in s, SI like t_end in TOML files (default 2.0204e-3 s = 2 program time units)")
    c.add_argument("--n-out", type=int, default=2001, help="number of output times (default 2001)")
    c.add_argument("--method", default=DEFAULT_METHOD, help=f"integration method (default {DEFAULT_METHOD})")
    c.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default 1e-10)")
    c.add_argument("--law", default=None, help="contact law of every contact: a name or an inline TOML table, e.g. "
                   "'{name = \"viscoelastic\", damping_time = 1e-7}' (default the elastic power law)")
    c.add_argument("--background-damping", type=float, default=0.0,
                   help="damping of every bead against the fixed frame, kg/s (default 0)")
    c.add_argument("--gap", type=float, default=0.0, help="gap of every contact at rest, m (default 0)")
    c.set_defaults(func=_container)
    i = sub.add_parser("info", help="print a summary of a chainode netCDF file or sweep folder",
                       description="Provenance, method and tolerances, dims, recorded beads and variables, and "
                                   "one line per run of a file written by chainode.save_dataset; for a sweep "
                                   "folder the points, swept parameters and outcomes.",
                       epilog="examples:\n  chainode info out/run_container.nc\n  chainode info results/lam",
                       formatter_class=raw)
    i.add_argument("file", help="a .nc file written by chainode.save_dataset, or a folder written by chainode sweep")
    i.set_defaults(func=_info)
    v = sub.add_parser("validate", help="check a netCDF file against the chainode data schema (exit 0 if valid)",
                       description="Check a file against the chainode data schema: exit 0 if it is valid, 1 "
                                   "with every problem listed if not.",
                       epilog="example:\n  chainode validate out/run_container.nc", formatter_class=raw)
    v.add_argument("file", help="a .nc file written by chainode.save_dataset, or a folder written by chainode sweep")
    v.set_defaults(func=_validate)
    w = sub.add_parser("sweep", help="run (or resume) a parameter sweep described by a TOML file",
                       description="Run the points of a sweep configuration, one netCDF file per block in --out; "
                                   "running it again resumes it.",
                       epilog="examples:\n  chainode sweep studies/sweep_container_lambda.toml --out results/lam "
                              "--workers 2\n  chainode sweep CONFIG.toml --out DIR --scheduler tcp://host:8786\n"
                              "  chainode sweep CONFIG.toml --out DIR --local-dask", formatter_class=raw)
    w.add_argument("config", help="the sweep configuration (TOML; see docs/sweep.rst)")
    w.add_argument("--out", required=True, help="output directory (sweep.json and one netCDF file per block)")
    where = w.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, help="address of a dask.distributed scheduler (tcp://host:port)")
    where.add_argument("--local-dask", action="store_true", help="run on a local Dask cluster (127.0.0.1)")
    w.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    shown = w.add_mutually_exclusive_group()
    shown.add_argument("--progress", action="store_true", default=None,
                       help="report progress: a bar on a terminal, one line per update (at most every 10 s) "
                            "on standard error otherwise, e.g. in a batch job's log (default: a bar on a "
                            "terminal only)")
    shown.add_argument("--quiet", dest="progress", action="store_false", help="no progress report")
    sym = w.add_mutually_exclusive_group()
    sym.add_argument("--no-symmetry", dest="symmetry", action="store_false", default=None,
                     help="solve every point directly (default: the configuration's use_symmetry, true unless "
                          "it says otherwise: points that are images of one another under the scaling group are "
                          "rescaled from one solve)")
    sym.add_argument("--symmetry", dest="symmetry", action="store_true", help="use symmetry even if the "
                     "configuration says use_symmetry = false")
    w.add_argument("--verify", type=float, default=None, metavar="FRACTION",
                   help="fraction of the rescaled points also solved directly as a check (default: the "
                        "configuration's verify, 0.001; at least one per group)")
    w.add_argument("--complevel", type=int, default=None, metavar="LEVEL",
                   help="zlib level of the block files written, 0 (not compressed) to 4 (default: the "
                        "configuration's complevel, 0; a folder resumes at any level)")
    w.set_defaults(func=_sweep)
    r = sub.add_parser("run", help="solve one scene described by a TOML file and write a netCDF file",
                       description="Build the chain and scene of CONFIG, solve it, write the result with "
                                   "chainode.save_dataset and print a summary. A failed solve is written too "
                                   "(success = 0) and exits with status 1.",
                       epilog="tables of CONFIG: [chain] [scene] [solver] [output]; an unknown key is an error "
                              "naming it\n(see the CLI page of the documentation).\n\nexample:\n"
                              "  chainode run studies/run_container.toml --out container.nc --overwrite",
                       formatter_class=raw)
    r.add_argument("config", help="the run configuration (TOML)")
    r.add_argument("--out", default=None, help="netCDF file to write (default: [output] path of CONFIG)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    r.set_defaults(func=_run)
    s = sub.add_parser("study", help="run one of the study scripts of studies/ by name",
                       description="Run studies/NAME.py with the arguments that follow NAME, with this "
                                   "Python; the exit status is the script's.",
                       epilog="examples:\n  chainode study --list\n  chainode study exponents --help\n"
                              "  chainode study self_similarity --quick --out out/ss", formatter_class=raw)
    s.add_argument("--list", action="store_true", help="list the studies and exit")
    s.add_argument("name", nargs="?", help="the study (a script name in studies/, without .py)")
    s.add_argument("args", nargs=argparse.REMAINDER, help="arguments passed on to the study")
    s.set_defaults(func=_study)
    g = sub.add_parser("plot", help="draw a figure from a chainode netCDF file",
                       description="Left: the displacement of one bead against time for every lam; right: a "
                                   "space-time picture (bead against time, velocity as colour) of one run. "
                                   "Program units (10 um, 1.0102 ms).",
                       epilog="example:\n  chainode plot out/self_similarity/self_similarity.nc --bead 28 "
                              "--out fig.png", formatter_class=raw)
    g.add_argument("file", help="a .nc file written by chainode.save_dataset, or the folder of a sweep over lam alone")
    g.add_argument("--bead", type=int, default=None, help="1-based bead label (default 28 if recorded, else the "
                                                          "middle recorded bead)")
    g.add_argument("--lam", type=float, default=None, help="run of the space-time picture (default the first)")
    g.add_argument("--out", default=None, help="image file to write (default FILE with .png)")
    g.add_argument("--overwrite", action="store_true", help="replace an existing image file")
    g.set_defaults(func=_plot)
    wv = sub.add_parser("waves", help="wave diagnostics of a saved run: arrival and peak times, speed, "
                                      "Nesterenko, energy per section and interface",
                        description="Solve each run of FILE again with its method and tolerances and report "
                                    "event-located arrival and peak times, the solitary wave's speed, peak "
                                    "velocity, force and width beside Nesterenko's continuum wave, the energy "
                                    "per section at t_end and the energy and momentum carried across each "
                                    "interface by the first passage (see the wave-diagnostics page).",
                        epilog="examples:\n  chainode waves out/run_container.nc\n"
                               "  chainode waves sweep.nc --lam 8 --out waves.nc", formatter_class=raw)
    wv.add_argument("file", help="a .nc file written by chainode.save_dataset")
    wv.add_argument("--lam", type=float, default=None, help="only the run at this lam (default every run)")
    wv.add_argument("--out", default=None, help="also write the diagnostics to this netCDF file")
    wv.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    wv.set_defaults(func=_waves)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the ``chainode`` command with ``argv`` (default: the process's arguments).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name.

    Returns
    -------
    int
        The exit status: 0 success, 1 a chainode error (its message printed on standard
        error) or a failed or suspect run, 2 a usage error, 130 an interrupt (Ctrl-C).
        ``--help`` and ``--version`` return 0.

    Examples
    --------
    >>> from chainode.cli import main
    >>> main(["--version"])                      # doctest: +ELLIPSIS
    chainode ...
    0
    """
    from .errors import ChainodeError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:                      # --help, --version (0) and usage errors (2)
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except ChainodeError as e:
        print(f"chainode: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:                    # Ctrl-C: files already written are complete, the rest is not
        print("chainode: interrupted; every file written before the interrupt is complete (a sweep resumes "
              "where it stopped when run again)", file=sys.stderr)
        return 130


def run() -> NoReturn:
    """The ``chainode`` console command: :func:`main` on the process's arguments, then exit with its status.

    After an interrupt (status 130) the process ends at once, once the standard
    streams are flushed (``os._exit``): by then every file chainode wrote is complete
    and closed and every temporary file removed, and the interpreter's own shutdown
    (0.5–1.5 s with xarray, dask and numba loaded, on a busy machine) would only
    delay the exit that Ctrl-C asks for.
    """
    code = main()
    if code == 130:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(130)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
