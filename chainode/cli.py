"""The ``chainode`` command."""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _container(args: argparse.Namespace) -> int:
    import numpy as np

    from . import PROGRAM_UNITS as PU
    from . import Chain, Scene, solve

    chain = Chain.container()
    scene = Scene(chain, impact_velocity=args.velocity, t_end=PU.to_si(args.t_end, "time"),
                  n_out=args.n_out)
    traj = solve(scene, method=args.method, rtol=args.rtol)
    s = traj.stats
    t28 = PU.from_si(traj.arrival_time(28), "time")
    t140 = PU.from_si(traj.arrival_time(140), "time")
    x28 = PU.from_si(np.nanmax(np.abs(traj.bead_series(28))), "length")
    print("chainode: the granular container (20 x 4 mm, 100 x 2 mm, 20 x 4 mm steel beads)")
    print(f"  impact velocity      {args.velocity:g} m/s = {PU.from_si(args.velocity, 'velocity'):.4g} program units")
    print(f"  method               {s.method} (rtol {args.rtol:g}): {s.nsteps} steps, "
          f"{s.nrhs} RHS calls, {s.wall_time:.3f} s")
    print(f"  energy drift         {traj.energy_error:.3e} (relative, max over {traj.time.size} output times)")
    print(f"  wave reaches bead 28 at t = {t28:.4f} program time units ({traj.arrival_time(28) * 1e3:.4f} ms)")
    print(f"  wave reaches bead 140 at t = {t140:.4f} program time units ({traj.arrival_time(140) * 1e3:.4f} ms)")
    print(f"  max |x| of bead 28   {x28:.4g} program length units")
    return 0


def _info(args: argparse.Namespace) -> int:
    from .dataset import describe_dataset
    from .netcdf import load_dataset

    print(describe_dataset(load_dataset(args.file), name=args.file))
    return 0


def _validate(args: argparse.Namespace) -> int:
    from .netcdf import load_dataset

    ds = load_dataset(args.file)
    print(f"{args.file}: valid chainode dataset (schema {ds.attrs['chainode_schema_version']}, "
          f"{ds.sizes['lam']} run(s), {int(ds['success'].sum())} succeeded)")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep_command

    return run_sweep_command(args.config, args.out, scheduler=args.scheduler, local_dask=args.local_dask,
                             workers=args.workers)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="chainode", description="Numerical studies of granular chains.")
    p.add_argument("--version", action="version", version=f"chainode {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    c = sub.add_parser("container", help="solve the paper's granular container and print a summary")
    c.add_argument("--velocity", type=float, default=0.2, help="impact velocity of bead 1, m/s (default 0.2)")
    c.add_argument("--t-end", type=float, default=2.0, help="end time in program time units (default 2)")
    c.add_argument("--n-out", type=int, default=2001, help="number of output times (default 2001)")
    c.add_argument("--method", default="RK45", help="integration method (default RK45)")
    c.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default 1e-10)")
    c.set_defaults(func=_container)
    i = sub.add_parser("info", help="print a summary of a chainode netCDF file")
    i.add_argument("file", help="a .nc file written by chainode.save_dataset")
    i.set_defaults(func=_info)
    v = sub.add_parser("validate", help="check a netCDF file against the chainode data schema (exit 0 if valid)")
    v.add_argument("file", help="a .nc file written by chainode.save_dataset")
    v.set_defaults(func=_validate)
    w = sub.add_parser("sweep", help="run (or resume) a parameter sweep described by a TOML file")
    w.add_argument("config", help="the sweep configuration (TOML; see docs/sweep.rst)")
    w.add_argument("--out", required=True, help="output directory (sweep.json and one netCDF file per block)")
    where = w.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, help="address of a dask.distributed scheduler (tcp://host:port)")
    where.add_argument("--local-dask", action="store_true", help="run on a local Dask cluster (127.0.0.1)")
    w.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    w.set_defaults(func=_sweep)
    return p


def main(argv: list[str] | None = None) -> int:
    from .errors import ChainodeError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ChainodeError as e:
        print(f"chainode: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
