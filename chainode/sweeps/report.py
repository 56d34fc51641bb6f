"""What ``chainode sweep`` and ``chainode info`` print about a sweep."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from ..errors import InputError
from .executors import cpu_count
from .run import sweep
from .spec import load_sweep_config
from .store import CONFIG_FILE

__all__ = ["describe_sweep", "run_sweep_command", "symmetry_line"]


def describe_sweep(ds, name: str = "sweep") -> str:
    """A readable summary of a sweep opened with :func:`open_sweep`.

    Examples
    --------
    See :func:`sweep`; ``chainode info DIR`` prints this.
    """
    import xarray as xr

    if not isinstance(ds, xr.Dataset) or "sweep_format" not in ds.attrs or "point" not in ds.dims:
        raise InputError("ds: expected a sweep opened with chainode.open_sweep")
    n = ds.sizes["point"]
    ok = int(ds["success"].sum())
    suspect = int(ds["suspect"].sum()) if "suspect" in ds else 0
    lines = [f"{name}: chainode parameter sweep, {n} of {int(ds.attrs.get('n_points', n))} points "
             f"({ds.attrs.get('n_blocks_present', '?')} of {ds.attrs.get('n_blocks', '?')} blocks)",
             f"  title      {ds.attrs.get('title', '')}",
             f"  outcome    {ok} succeeded, {n - ok} failed, {suspect} flagged suspect"]
    if "rescaled_from" in ds:
        rescaled = int((ds["rescaled_from"] >= 0).sum())
        checked = np.isfinite(ds["verify_residual"].values)
        mode = str(ds.attrs.get("symmetry", "?")).split(":")[0]
        line = f"  symmetry   {mode}: {n - rescaled} solved, {rescaled} rescaled"
        if checked.any():
            line += (f", {int(checked.sum())} checked (largest disagreement "
                     f"{float(np.max(ds['verify_residual'].values[checked])):.2g})")
        lines.append(line)
    swept = str(ds.attrs.get("swept", "")).split()
    for key in swept:
        if key not in ds.coords:
            continue
        v = ds[key].values
        if np.issubdtype(v.dtype, np.number):
            lines.append(f"  swept      {key}: {np.unique(v).size} values, {np.nanmin(v):g} .. {np.nanmax(v):g}")
        else:
            lines.append(f"  swept      {key}: {sorted({str(x) for x in v})}")
    lines.append(f"  recorded   {ds.attrs.get('quantities', '')} of beads {ds['bead'].values.tolist()} "
                 f"at {ds.sizes['time']} output times")
    if n - ok:
        bad = ds["message"].values[ds["success"].values == 0]
        lines.append(f"  first failure: {bad[0]}")
    return "\n".join(lines)


def symmetry_line(r) -> str:
    """What symmetry did in one call of :func:`sweep` (one line)."""
    if not r.symmetry:
        return "off: every point solved directly"
    text = f"on: {r.solved} solved, {r.rescaled} rescaled from an image's solve"
    if r.verified:
        text += f"; {r.verified} checked by a direct solve, largest disagreement {r.verify_residual:.2g}"
        if r.verify_floor == r.verify_floor:
            text += f" (the direct solve's own rounding floor: {r.verify_floor:.2g})"
    if r.flagged:
        text += f"; {r.flagged} FLAGGED (a check disagreed beyond the solver's error)"
    return text


def run_sweep_command(config: str | os.PathLike, out: str | os.PathLike, *, scheduler: str | None = None,
                      local_dask: bool = False, workers: int | None = None, progress: bool | None = None,
                      use_symmetry: bool | None = None, verify: float | None = None,
                      complevel: int | None = None) -> int:
    """``chainode sweep CONFIG.toml --out DIR``: run or resume a sweep and print a summary.

    Returns the exit status: 0 when every block is written (failed points are
    recorded in the data, and counted in the summary). ``complevel`` overrides the configuration's
    (``--complevel``, checked as the setting is).
    """
    spec = load_sweep_config(config)
    if complevel is not None:
        spec = replace(spec, complevel=complevel)
    where = (f"the Dask scheduler at {scheduler}" if scheduler else "a local Dask cluster" if local_dask
             else "this process" if workers == 1 else f"{workers or cpu_count()} worker processes")
    print(f"chainode sweep: {spec.n_points} points in {spec.n_blocks} blocks of {spec.block_size}, "
          f"swept {', '.join(spec.swept) or 'nothing'}; on {where}")
    r = sweep(spec, out, workers=workers, scheduler=scheduler, local_dask=local_dask, progress=progress,
              use_symmetry=use_symmetry, verify=verify)
    level = "not compressed" if spec.complevel == 0 else f"zlib level {spec.complevel}"
    ran = ""
    if r.workers == 1 and workers != 1 and not (scheduler or local_dask):
        ran = " in this process (one task with little to write: no pool started)"
    print(f"  computed {r.computed} points ({r.failed} failed), {r.resumed} already done, "
          f"in {r.elapsed:.2f} s{ran}")
    print(f"  symmetry  {symmetry_line(r)}")
    print(f"  output    {r.path}{os.sep} ({CONFIG_FILE} and {r.n_blocks} block files, {level}); "
          "open it with chainode.open_sweep")
    return 0 if r.complete else 1
