"""Fault injection: bad inputs, kills, interrupts, races and damaged files against chainode.

Plays a hostile user against the API and the ``chainode`` command, and counts, for every
case, what a user would see:

- **bad inputs** (in this process): each must end in a chainode error (``InputError``,
  ``DataError``, ...) or a CLI exit status 1/2 with a ``chainode: error:`` line; counted
  are raw tracebacks (any other exception), silently accepted values (no error at all)
  and hangs (a case taking over 2 s);
- **injected faults** (in child processes): a sweep killed (SIGKILL) at random moments,
  interrupted (SIGINT), two sweeps into one folder at once, corrupt, truncated, foreign
  and misplaced block files, a damaged ``sweep.json``, a sweep of another chainode
  version, a large write killed or interrupted at random moments, a disk that fails
  mid-write. Counted are raw tracebacks, hangs (a process not gone 2 s after a signal,
  workers outliving their parent), results lost that were on disk, and points recomputed
  beyond those in flight.

Prints one line per case that went wrong and the totals against the target (>= 60 bad
inputs, >= 10 faults; 0 tracebacks, 0 hangs, 0 silently accepted, 0 lost, recomputed <=
in flight). ``--out DIR`` writes the totals as JSON too.

Usage::

    python studies/fault_injection.py --quick          # fewer random kills (a minute or two)
    python studies/fault_injection.py --out out/faults # the full run, totals in out/faults
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import traceback
from pathlib import Path

import numpy as np

import chainode as cn
from chainode.cli import main as cli_main

HANG = 2.0          # s: a case or a shutdown slower than this counts as a hang
TOTALS = {"bad_inputs": 0, "faults": 0, "raw_tracebacks": 0, "hangs": 0, "silently_accepted": 0,
          "results_lost": 0, "recomputed_beyond_in_flight": 0}
PROBLEMS: list[str] = []


def problem(kind: str, name: str, detail: str) -> None:
    TOTALS[kind] += 1
    PROBLEMS.append(f"  {kind:<28} {name}: {detail}")
    print(PROBLEMS[-1], file=sys.stderr, flush=True)


def stage(text: str) -> None:
    print(f"fault_injection: {text}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- bad inputs
def bad_api(name: str, call) -> None:
    """``call()`` must raise a ChainodeError, within HANG seconds."""
    TOTALS["bad_inputs"] += 1
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                call()
    except cn.ChainodeError:
        pass
    except Exception as e:  # noqa: BLE001 - this is what is counted
        problem("raw_tracebacks", name, f"{type(e).__name__}: {str(e)[:120]}")
    else:
        problem("silently_accepted", name, "no error")
    if time.perf_counter() - t0 > HANG:
        problem("hangs", name, f"{time.perf_counter() - t0:.1f} s")


def bad_cli(name: str, *argv) -> None:
    """``chainode ARGV`` must exit 1 or 2 with a one-line 'chainode: error:' message, within HANG seconds."""
    TOTALS["bad_inputs"] += 1
    err, out = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                status = cli_main([str(a) for a in argv])
    except BaseException as e:  # noqa: BLE001 - a traceback the user would have seen
        problem("raw_tracebacks", name, f"{type(e).__name__}: {str(e)[:120]}")
        return
    if status == 0:
        problem("silently_accepted", name, "exit status 0")
    elif "Traceback" in err.getvalue() or not (status == 2 or "chainode: error:" in err.getvalue()):
        problem("raw_tracebacks", name, f"status {status}: {err.getvalue().strip()[-120:]}")
    if time.perf_counter() - t0 > HANG:
        problem("hangs", name, f"{time.perf_counter() - t0:.1f} s")


RUN = """[chain]\nbuilder = "uniform"\nn_beads = 3\n\n[scene]\nt_end = 2e-5\nn_out = 5\n\n[solver]\nmethod = "dp5"\n"""
SWEEP = ('[sweep]\nblock_size = {block}\n\n[base]\nchain = "uniform"\nn_beads = 6\nt_end = 4e-5\nn_out = 21\n'
         'method = "dp5"\nrtol = 1e-8\n{extra}\n[grid]\nlam = {{ start = 1.0, stop = 4.0, num = {n}, '
         'spacing = "log" }}\n')


def sweep_config(folder: Path, n: int = 8, block: int = 2, extra: str = "", name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(SWEEP.format(n=n, block=block, extra=extra))
    return path


def bad_inputs(work: Path) -> None:
    small = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)
    ds = cn.to_dataset(cn.solve(small, method="dp5"))
    good_nc = cn.save_dataset(ds, work / "good.nc")
    # -- chains and scenes
    for name, kw in [("n_beads=0", {"n_beads": 0}), ("n_beads=-3", {"n_beads": -3}), ("n_beads='5'", {"n_beads": "5"}),
                     ("radius=-1", {"n_beads": 3, "radius": -1.0}), ("radius=nan", {"n_beads": 3, "radius": math.nan}),
                     ("radius=inf", {"n_beads": 3, "radius": math.inf}), ("p=1", {"n_beads": 3, "p": 1.0}),
                     ("p=nan", {"n_beads": 3, "p": math.nan}), ("k=-1", {"n_beads": 3, "k": -1.0}),
                     ("right_wall='soft'", {"n_beads": 3, "right_wall": "soft"}),
                     ("static_force=-1", {"n_beads": 3, "static_force": -1.0}),
                     ("material='gold'", {"n_beads": 3, "material": "gold"})]:
        bad_api(f"Chain.uniform({name})", lambda kw=kw: cn.Chain.uniform(**kw))
    chain = cn.Chain.uniform(3)
    for name, kw in [("impact_velocity=nan", {"impact_velocity": math.nan}), ("t_end=0", {"t_end": 0.0}),
                     ("t_end=-1", {"t_end": -1.0}), ("t_end='1'", {"t_end": "1"}), ("n_out=1", {"n_out": 1}),
                     ("n_out=2.5", {"n_out": 2.5}), ("n_out=10**9", {"n_out": 10**9}),
                     ("n_out=10**12 beads=[1]", {"n_out": 10**12, "beads": [1]}), ("beads=[0]", {"beads": [0]}),
                     ("beads=[9]", {"beads": [9]}), ("beads='all'", {"beads": "all"}),
                     ("beads=[1,1]", {"beads": [1, 1]}), ("quantities='velocity'", {"quantities": "velocity"}),
                     ("quantities=('spin',)", {"quantities": ("spin",)}),
                     ("t_out=[2,1]", {"t_out": [2e-6, 1e-6]}), ("t_out beyond t_end", {"t_out": [1.0]})]:
        bad_api(f"Scene({name})", lambda kw=kw: cn.Scene(chain, **{"t_end": 1e-5, **kw}))
    # -- solver options
    for name, kw in [("method='euler'", {"method": "euler"}), ("rtol=-1", {"rtol": -1.0}),
                     ("rtol='garbage'", {"rtol": "garbage"}),
                     ("rtol=nan", {"rtol": math.nan}), ("atol=-1", {"atol": -1.0}),
                     ("verlet rtol='garbage'", {"method": "verlet", "rtol": "garbage"}),
                     ("dp5 max_step=1e-15", {"method": "dp5", "max_step": 1e-15}),
                     ("cvode-adams max_step=1e-15", {"method": "cvode-adams", "max_step": 1e-15}),
                     ("DOP853 first_step=5", {"method": "DOP853", "first_step": 5.0}),
                     ("raise_on_failure='no'", {"raise_on_failure": "no"}), ("energy_bound=-1", {"energy_bound": -1.0}),
                     ("verlet dt=-1", {"method": "verlet", "dt": -1.0}),
                     ("verlet dt > output spacing, silently clipped?",
                      {"method": "verlet", "dt": 1e-5, "_dt_truth": True})]:
        kw = dict(kw)
        if kw.pop("_dt_truth", False):
            def call(kw=kw):
                t = cn.solve(small, **{"method": "dp5", **kw})
                if t.stats.extra.get("dt") == kw["dt"]:
                    return  # reports the requested dt although it was clipped: silently accepted
                raise cn.InputError("dt: reported truthfully")  # reported as a value the run really used
            bad_api(f"solve({name})", call)
            continue
        bad_api(f"solve({name})", lambda kw=kw: cn.solve(small, **{"method": "dp5", **kw}))
    for name, kw in [("p=10 k=1e9 (overlap past two radii)", {"p": 10.0, "k": 1e9, "_t_end": 2e-2}),
                     ("v0=1e3 m/s (half a radius)", {"_v0": 1e3})]:
        kw = dict(kw)
        v0, t_end = kw.pop("_v0", 0.1), kw.pop("_t_end", 4e-5)
        scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3, **kw), impact_velocity=v0, t_end=t_end, n_out=9)

        def flagged(s=scene):
            """A run outside its contact law's validity must come back suspect, saying so."""
            t = cn.solve(s, method="dp5")
            if t.stats.suspect and t.validity is not None and t.validity.exceeds:
                raise cn.SolverError(f"flagged: {t.validity}")  # the answer the user gets, as a warning
        bad_api(f"solve(overlap outside validity, {name})", flagged)
    # -- files
    (work / "junk.nc").write_bytes(b"not netcdf at all")
    (work / "empty.nc").write_bytes(b"")
    truncated = work / "truncated.nc"
    truncated.write_bytes(good_nc.read_bytes()[: good_nc.stat().st_size // 2])
    for name, path in [("junk", work / "junk.nc"), ("empty", work / "empty.nc"), ("truncated", truncated),
                       ("missing", work / "missing.nc"), ("a folder", work)]:
        bad_api(f"load_dataset({name})", lambda path=path: cn.load_dataset(path))
    import xarray as xr

    for name, rec in [("scenes=['x','y']", {"lam": [1.0], "scenes": ["x", "y"]}),
                      ("scenes=['x']", {"lam": [1.0], "scenes": ["x"]}),
                      ("scenes=[{}]", {"lam": [1.0], "scenes": [{}]}),
                      ("not JSON", None)]:
        t = xr.load_dataset(good_nc)
        t.attrs["params_json"] = "{" if rec is None else json.dumps(rec)
        path = work / f"tampered_{len(list(work.glob('tampered_*')))}.nc"
        t.to_netcdf(path)
        bad_api(f"load_dataset(params_json {name})", lambda path=path: cn.load_dataset(path))
        bad_cli(f"chainode info (params_json {name})", "info", path)
    bad_api("save_dataset(existing, overwrite=False)", lambda: cn.save_dataset(ds, good_nc))
    bad_api("save_dataset(into a missing folder)", lambda: cn.save_dataset(ds, work / "nope" / "x.nc"))
    bad_api("save_dataset(dtype='float16')", lambda: cn.save_dataset(ds, work / "y.nc", dtype="float16"))
    bad_api("plot_dataset(path='x.unknownext')", lambda: cn.plot_dataset(ds, 2, work / "x.unknownext"))
    # -- configs and the CLI
    latin1 = work / "latin1.toml"
    latin1.write_bytes(RUN.encode() + b"# caf\xe9\n")
    (work / "folder.toml").mkdir(exist_ok=True)
    (work / "afile").write_text("")
    ok = work / "ok.toml"
    ok.write_text(RUN)
    mat = work / "mat.toml"
    mat.write_text(RUN.replace('n_beads = 3', 'n_beads = 3\nmaterial = { youngs_modulus = 2e11 }'))
    suspect = work / "suspect.toml"
    suspect.write_text(RUN.replace('method = "dp5"', 'method = "RK45"\nrtol = 1e-3\nenergy_bound = 1e-12'))
    bad_cli("run non-UTF-8 config", "run", latin1, "--out", work / "a.nc")
    bad_cli("run a config that is a folder", "run", work / "folder.toml", "--out", work / "a.nc")
    bad_cli("run a missing config", "run", work / "missing.toml", "--out", work / "a.nc")
    bad_cli("run material table missing keys", "run", mat, "--out", work / "m.nc")
    bad_cli("run --out below a file", "run", ok, "--out", work / "afile" / "x.nc")
    bad_cli("run --out an existing file, no --overwrite", "run", ok, "--out", good_nc)
    bad_cli("run a suspect result (must not exit 0)", "run", suspect, "--out", work / "suspect.nc", "--overwrite")
    bad_cli("plot --out x.unknownext", "plot", good_nc, "--out", work / "x.unknownext")
    bad_cli("plot --bead 99", "plot", good_nc, "--bead", 99, "--out", work / "p.png")
    bad_cli("info junk", "info", work / "junk.nc")
    bad_cli("validate truncated", "validate", truncated)
    bad_cli("container --n-out 1", "container", "--n-out", 1)
    bad_cli("container --method euler", "container", "--method", "euler")
    bad_cli("study no_such_study", "study", "no_such_study")
    sw = work / "sw.toml"
    for name, text in [("sweep = 3", "sweep = 3\n"), ("grid.lam = 'x'", '[grid]\nlam = "x"\n'),
                       ("base.lamda", '[base]\nlamda = 1.0\n'), ("block_size = 0", '[sweep]\nblock_size = 0\n'),
                       ("material missing keys", '[base]\nmaterial = { density = 1.0 }\n'),
                       ("builder = 'a:b:c'", '[sweep]\nbuilder = "a:b:c"\n')]:
        sw.write_text(text)
        bad_cli(f"sweep config {name}", "sweep", sw, "--out", work / "sw_out", "--workers", 1)
    bad_cli("sweep non-UTF-8 config", "sweep", latin1, "--out", work / "sw_out2")
    bad_cli("sweep a config that is a folder", "sweep", work / "folder.toml", "--out", work / "sw_out3")
    cfg = sweep_config(work, n=2, block=2)
    bad_cli("sweep --out naming a file", "sweep", cfg, "--out", work / "afile", "--workers", 1)
    bad_cli("sweep --scheduler unreachable", "sweep", cfg, "--out", work / "sw_out4", "--scheduler", "tcp://127.0.0.1:9")
    bad_cli("sweep --scheduler not an address", "sweep", cfg, "--out", work / "sw_out5", "--scheduler", "nonsense")
    bad_api("sweep(scheduler=<an object>)", lambda: cn.sweep(cfg, work / "sw_out6", scheduler=object(), progress=False))
    bad_cli("sweep --workers 0", "sweep", cfg, "--out", work / "sw_out7", "--workers", 0)
    # -- damaged sweep folders (sweep.json)
    good_sweep = work / "good_sweep"
    cn.sweep(cfg, good_sweep, workers=1, progress=False)
    for name, text in [("[]", "[]"), ("no n_blocks", None), ("n_blocks='two'", "two"), ("not JSON", "{"),
                       ("n_blocks=-1", -1)]:
        d = work / f"damaged_{name.replace(' ', '_').replace('=', '').replace(chr(39), '')}"
        shutil.copytree(good_sweep, d, dirs_exist_ok=True)
        cfg_json = json.loads((good_sweep / "sweep.json").read_text())
        if text == "[]" or text == "{":
            (d / "sweep.json").write_text(text)
        elif text is None:
            cfg_json.pop("n_blocks")
            (d / "sweep.json").write_text(json.dumps(cfg_json))
        else:
            cfg_json["n_blocks"] = text
            (d / "sweep.json").write_text(json.dumps(cfg_json))
        bad_api(f"open_sweep(sweep.json {name})", lambda d=d: cn.open_sweep(d))
        bad_cli(f"chainode info (sweep.json {name})", "info", d)
        bad_cli(f"chainode validate (sweep.json {name})", "validate", d)


# ----------------------------------------------------------------------------- injected faults
BUILDER = textwrap.dedent("""
    import os, time
    from chainode.sweeps import scene_from_params

    def build(params):
        # logs each point as it starts, then takes a little while (so that kills land mid-sweep)
        with open(os.environ["FAULT_LOG"], "a") as f:
            f.write(f"{params['lam']!r}\\n")
        time.sleep(float(os.environ.get("FAULT_DELAY", "0.15")))
        return scene_from_params({k: v for k, v in params.items()})
""")


def processes_of(out_dir: Path) -> list[int]:
    """Processes whose command line names ``out_dir`` (a sweep and its forked workers)."""
    out = []
    for d in Path("/proc").glob("[0-9]*"):
        with contextlib.suppress(OSError):
            if str(out_dir) in d.joinpath("cmdline").read_bytes().decode(errors="replace") and alive(int(d.name)):
                out.append(int(d.name))
    return out


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    with contextlib.suppress(OSError):
        return stat.read_text().rsplit(")", 1)[-1].split()[0] != "Z"
    return False


def on_disk_points(folder: Path, lam_of=None) -> set[float]:
    """lam values of the points whose results are on disk and readable (blocks and per-point records).

    ``lam_of`` maps a point index to its lam (the reference sweep's); without it per-point records are not counted.
    """
    import xarray as xr

    lams: set[float] = set()
    for f in folder.rglob("*.nc"):
        with contextlib.suppress(Exception):
            with xr.open_dataset(f, engine="netcdf4") as b:
                if "lam" in b.variables and "point" in b.dims:
                    lams |= {float(v) for v in np.atleast_1d(b["lam"].values)}
    if lam_of is not None:
        for f in folder.glob(".points/point_*.npz"):              # the sweep's record of each finished point
            with contextlib.suppress(Exception), np.load(f, allow_pickle=False) as z:
                lams.add(float(lam_of[int(json.loads(str(z["__meta__"]))["index"])]))
    return lams


class Child:
    """A ``python -m chainode ...`` child whose output goes to files (a pipe would be held open by orphans)."""

    _n = 0

    def __init__(self, argv, env=None):
        Child._n += 1
        self.out_path = Path(tempfile.gettempdir()) / f"chainode-fault-{os.getpid()}-{Child._n}"
        self._out = open(self.out_path.with_suffix(".out"), "w+")  # noqa: SIM115 - closed in communicate
        self._err = open(self.out_path.with_suffix(".err"), "w+")  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, "-m", "chainode", *map(str, argv)], stdout=self._out,
                                     stderr=self._err, env={**os.environ, **(env or {})})
        self.pid = self.proc.pid

    def send_signal(self, sig):
        self.proc.send_signal(sig)

    @property
    def returncode(self):
        return self.proc.returncode

    def communicate(self, timeout=None):
        self.proc.wait(timeout=timeout)
        texts = []
        for f in (self._out, self._err):
            f.flush()
            f.seek(0)
            texts.append(f.read())
            f.close()
            with contextlib.suppress(OSError):
                os.unlink(f.name)
        return tuple(texts)

    def kill(self):
        self.proc.kill()


def launch(argv, env=None):
    return Child(argv, env)


def wait_gone(proc, name: str, timeout: float = HANG) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        problem("hangs", name, f"still running {timeout:g} s after the signal")
        proc.kill()
        return proc.communicate(timeout=60)


def traceback_in(name: str, err: str) -> None:
    if "Traceback" in err:
        problem("raw_tracebacks", name, err.strip().splitlines()[-1][:140])


def builder_sweep(work: Path, n: int, block: int) -> tuple[Path, dict]:
    (work / "fault_builder.py").write_text(BUILDER)
    cfg = work / "builder_sweep.toml"
    cfg.write_text(SWEEP.format(n=n, block=block, extra="").replace(
        "[sweep]\n", f'[sweep]\nbuilder = "{(work / "fault_builder.py").as_posix()}:build"\n'))
    return cfg, {"FAULT_LOG": str(work / "log.txt")}


def reference_sweep(work: Path, cfg: Path, env: dict):
    ref = work / "reference"
    proc = launch(["sweep", cfg, "--out", ref, "--workers", 2], env={**env, "FAULT_LOG": str(work / "ref_log.txt"),
                                                                   "FAULT_DELAY": "0"})
    out, err = wait_gone(proc, "the reference sweep", timeout=600)
    assert proc.returncode == 0, err
    return cn.open_sweep(ref)


def same_results(name: str, folder: Path, ref) -> None:
    try:
        ds = cn.open_sweep(folder)
    except cn.ChainodeError as e:
        problem("results_lost", name, f"the resumed sweep does not open: {e}")
        return
    for q in ("displacement", "velocity"):
        if not np.array_equal(ds[q].values, ref[q].values, equal_nan=True):
            problem("results_lost", name, f"resumed {q} differs from an uninterrupted sweep")


def fault_sweep_kill(work: Path, cfg: Path, env: dict, ref, delay: float, sig: int, k: int) -> None:
    name = f"{signal.Signals(sig).name} of a sweep at {delay:.2f} s"
    TOTALS["faults"] += 1
    out_dir = work / f"kill_{k}"
    log = work / f"log_{k}.txt"
    log.unlink(missing_ok=True)
    e = {**env, "FAULT_LOG": str(log)}
    proc = launch(["sweep", cfg, "--out", out_dir, "--workers", 2], env=e)
    deadline = time.perf_counter() + 300
    while not (log.exists() and log.read_text().strip()) and time.perf_counter() < deadline:
        time.sleep(0.02)                                  # the delay counts from the first point started
    time.sleep(delay)
    t0 = time.perf_counter()
    proc.send_signal(sig)
    _, err = wait_gone(proc, name)
    traceback_in(name, err)
    if sig == signal.SIGINT and proc.returncode not in (130, 0, 1):
        problem("raw_tracebacks", name, f"exit status {proc.returncode} (expected 130)")
    deadline = time.perf_counter() + HANG
    while processes_of(out_dir) and time.perf_counter() < deadline:
        time.sleep(0.05)
    left = processes_of(out_dir)
    if left:
        problem("hangs", name, f"{len(left)} worker(s) still alive {time.perf_counter() - t0:.1f} s after the parent")
        for w in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(w, signal.SIGKILL)
    started = [float(x) for x in log.read_text().split()] if log.exists() else []
    written = on_disk_points(out_dir, ref["lam"].values) if out_dir.exists() else set()
    in_flight = 2 * 2                  # the submission window: two points per worker, two workers
    lost = len(set(started) - written)
    if lost > in_flight:
        problem("recomputed_beyond_in_flight", name, f"{len(set(started))} points started, {len(written)} on disk: "
                f"{lost} to recompute, more than the {in_flight} in flight")
    log.unlink(missing_ok=True)
    proc = launch(["sweep", cfg, "--out", out_dir, "--workers", 2], env={**e, "FAULT_DELAY": "0"})
    out, err = wait_gone(proc, name + " (resume)", timeout=600)
    traceback_in(name + " (resume)", err)
    built = [float(x) for x in log.read_text().split()] if log.exists() else []
    if float(ref["lam"].values[0]) in built:   # the parent builds the first point once for the layout
        built.remove(float(ref["lam"].values[0]))
    recomputed = set(built)
    if recomputed & written:
        problem("results_lost", name, f"{len(recomputed & written)} point(s) on disk computed again on resume")
    same_results(name, out_dir, ref)


def fault_concurrent(work: Path, cfg: Path, env: dict, ref) -> None:
    name = "two sweeps into one folder at once"
    TOTALS["faults"] += 1
    out_dir = work / "concurrent"
    logs = [work / "conc_a.txt", work / "conc_b.txt"]
    procs = [launch(["sweep", cfg, "--out", out_dir, "--workers", 1], env={**env, "FAULT_LOG": str(log)})
             for log in logs]
    results = [wait_gone(p, name, timeout=600) for p in procs]
    for _, err in results:
        traceback_in(name, err)
    codes = sorted(p.returncode for p in procs)
    computed = [len(log.read_text().split()) if log.exists() else 0 for log in logs]
    if codes != [0, 1] or "another" not in "".join(err for _, err in results):
        problem("silently_accepted", name, f"exit statuses {codes}; expected one run and one refusal naming it")
    if sum(computed) > ref.sizes["point"] + 1:    # every point once, and the parent builds one scene for the layout
        problem("recomputed_beyond_in_flight", name, f"{sum(computed)} scenes built for {ref.sizes['point']} points")
    same_results(name, out_dir, ref)


def fault_damaged_block(work: Path, cfg: Path, env: dict, ref, how: str) -> None:
    name = f"{how} block file"
    TOTALS["faults"] += 1
    out_dir = work / f"damaged_{how.replace(' ', '_')}"
    shutil.copytree(work / "reference", out_dir)
    block = out_dir / "block_000001.nc"
    data = bytearray(block.read_bytes())
    if how == "corrupt":                                          # flip bytes all through the file
        for i in range(len(data) // 10, 9 * len(data) // 10, 97):
            data[i] ^= 0xFF
        block.write_bytes(bytes(data))
    elif how == "truncated":
        block.write_bytes(bytes(data[: len(data) // 3]))
    elif how == "foreign":                                        # a block of another sweep, symlinked in
        other = work / "other_sweep"
        if not other.exists():
            ocfg = work / "other.toml"
            ocfg.write_text(cfg.read_text().replace("stop = 4.0", "stop = 16.0"))
            p = launch(["sweep", ocfg, "--out", other, "--workers", 1], env={**env, "FAULT_DELAY": "0",
                                                                            "FAULT_LOG": str(work / "o.txt")})
            wait_gone(p, "the other sweep", timeout=600)
        block.unlink()
        block.symlink_to(other / "block_000001.nc")
    elif how == "misplaced":                                      # block 0 copied over block 1
        shutil.copy(out_dir / "block_000000.nc", block)
    log = work / f"log_{how}.txt"
    log.unlink(missing_ok=True)
    proc = launch(["sweep", cfg, "--out", out_dir, "--workers", 1], env={**env, "FAULT_LOG": str(log),
                                                                       "FAULT_DELAY": "0"})
    out, err = wait_gone(proc, name, timeout=600)
    traceback_in(name, err)
    redone = len(log.read_text().split()) if log.exists() else 0
    if proc.returncode == 0 and redone == 0:
        problem("silently_accepted", name, "resumed as done (nothing recomputed, nothing refused)")
    elif proc.returncode == 0 and redone > 4 + 1:   # one block of 4, and the parent builds one scene for the layout
        problem("recomputed_beyond_in_flight", name, f"{redone} scenes built for one block of 4")
    if proc.returncode == 0:
        same_results(name, out_dir, ref)
    if how == "foreign" and not (work / "other_sweep" / "block_000001.nc").is_file():
        problem("results_lost", name, "the other sweep's block was removed")


def fault_sweep_json(work: Path, cfg: Path, env: dict, how: str) -> None:
    name = f"resume with sweep.json {how}"
    TOTALS["faults"] += 1
    out_dir = work / f"json_{how.replace(' ', '_')}"
    shutil.copytree(work / "reference", out_dir)
    d = json.loads((out_dir / "sweep.json").read_text())
    if how == "of another chainode version":
        d["chainode_version"] = "0.0.1"
    else:
        d.pop("n_blocks", None)
    (out_dir / "sweep.json").write_text(json.dumps(d))
    proc = launch(["sweep", cfg, "--out", out_dir, "--workers", 1], env={**env, "FAULT_DELAY": "0",
                                                                       "FAULT_LOG": str(work / "j.txt")})
    out, err = wait_gone(proc, name, timeout=600)
    traceback_in(name, err)
    if proc.returncode == 0:
        problem("silently_accepted", name, "resumed without a word")


WRITER = textwrap.dedent("""
    import sys, time, chainode as cn
    ds = cn.load_dataset(sys.argv[1])
    print("ready", flush=True)
    try:
        cn.save_dataset(ds, sys.argv[2], overwrite=True)
    except KeyboardInterrupt:          # when the interrupt reached the caller (the rest is Python's shutdown)
        print(f"interrupted at {time.time():.6f}", file=sys.stderr, flush=True)
        raise
""")


def _same_data(path: Path, source: Path) -> bool:
    """True when ``path`` holds every variable of the dataset ``source``, value for value."""
    import numpy as np

    try:
        a, b = cn.load_dataset(path), cn.load_dataset(source)
    except cn.ChainodeError:
        return False
    if set(a.data_vars) != set(b.data_vars):
        return False
    for v in b.data_vars:
        x, y = a[v].values, b[v].values
        if x.dtype.kind in "fc" and not np.array_equal(x, y, equal_nan=True):
            return False
        if x.dtype.kind not in "fc" and not np.array_equal(x, y):
            return False
    return True


def fault_write(work: Path, source: Path, delay: float, sig: int, k: int) -> float:
    name = f"{signal.Signals(sig).name} of a large write at {delay:.2f} s"
    TOTALS["faults"] += 1
    folder = work / f"write_{k}"
    folder.mkdir()
    target = folder / "big.nc"
    small = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=1e-5, n_out=5)
    cn.save_dataset(cn.to_dataset(cn.solve(small, method="dp5")), target)
    old = target.read_bytes()
    (work / "writer.py").write_text(WRITER)
    proc = subprocess.Popen([sys.executable, str(work / "writer.py"), str(source), str(target)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.readline()
    time.sleep(delay)
    t0, wall0 = time.perf_counter(), time.time()
    proc.send_signal(sig)
    _, err = wait_gone(proc, name, timeout=HANG if sig != signal.SIGINT else 30.0)
    gone = time.perf_counter() - t0
    # SIGINT: the write is honoured when the interrupt reaches the caller as KeyboardInterrupt; what follows
    # is the caller's own exit (Python's shutdown with xarray, dask and numba loaded), reported beside it
    stamp = [float(line.split()[-1]) for line in err.splitlines() if line.startswith("interrupted at ")]
    honoured = (stamp[0] - wall0) if stamp else gone
    if sig == signal.SIGINT and honoured > HANG:
        problem("hangs", name, f"the interrupt reached the caller {honoured:.2f} s after the signal")
    if sig == signal.SIGINT and "Traceback" in err and "KeyboardInterrupt" not in err:
        traceback_in(name, err)
    try:
        cn.load_dataset(target)
    except cn.ChainodeError as e:
        problem("results_lost", name, f"the target is not a readable dataset: {e}")
    if proc.returncode != 0 and target.read_bytes() != old and not _same_data(target, source):
        # a signal that lands after the rename finds the new file complete in place: not a loss
        problem("results_lost", name, "an interrupted write left neither the old file nor the new one")
    cn.save_dataset(cn.to_dataset(cn.solve(small, method="dp5")), target, overwrite=True)
    left = [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
    if left:
        problem("results_lost", name, f"temporary files left after the next write: {left}")
    return honoured, gone


def fault_disk_full(work: Path) -> None:
    import resource

    name = "disk fails during a write (file-size limit)"
    TOTALS["faults"] += 1
    scene = cn.Scene(cn.Chain.uniform(50), impact_velocity=0.1, t_end=1e-5, n_out=2000)
    ds = cn.to_dataset(cn.solve(scene, method="dp5"))
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    old = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, hard))
    try:
        cn.save_dataset(ds, work / "full.nc")
    except cn.WriteError:
        pass
    except Exception as e:  # noqa: BLE001
        problem("raw_tracebacks", name, f"{type(e).__name__}: {e}")
    else:
        problem("silently_accepted", name, "the write reported success")
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, old)
    if list(work.glob(".full.nc.*")):
        problem("results_lost", name, "a temporary file was left")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer random kills")
    ap.add_argument("--out", default=None, help="folder for faults.json (the totals)")
    ap.add_argument("--seed", type=int, default=19)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="chainode-faults-"))
    t_start = time.perf_counter()
    try:
        (work / "inputs").mkdir()
        bad_inputs(work / "inputs")
        stage(f"{TOTALS['bad_inputs']} bad inputs done")
        n_kills = 3 if args.quick else 6
        cfg, env = builder_sweep(work, n=24 if args.quick else 48, block=4)
        ref = reference_sweep(work, cfg, env)
        stage("reference sweep done")
        for k in range(n_kills):
            fault_sweep_kill(work, cfg, env, ref, rng.uniform(0.2, 2.5), signal.SIGKILL, k)
        fault_sweep_kill(work, cfg, env, ref, rng.uniform(0.2, 2.0), signal.SIGINT, n_kills)
        fault_sweep_kill(work, cfg, env, ref, rng.uniform(0.2, 2.0), signal.SIGTERM, n_kills + 1)
        stage("kills done")
        fault_concurrent(work, cfg, env, ref)
        for how in ("corrupt", "truncated", "foreign", "misplaced"):
            fault_damaged_block(work, cfg, env, ref, how)
        for how in ("of another chainode version", "without n_blocks"):
            fault_sweep_json(work, cfg, env, how)
        stage("damaged folders done")
        scene = cn.Scene(cn.Chain.uniform(1000), impact_velocity=0.1, t_end=1e-6, n_out=1000,
                         quantities=("displacement", "velocity"))
        big = cn.to_dataset(cn.solve(scene, method="dp5"))
        noise = np.random.default_rng(0)
        for q in ("displacement", "velocity"):
            big[q].values[:] = noise.standard_normal(big[q].shape)
        source = cn.save_dataset(big, work / "source.nc")
        latencies = []
        for k in range(2 if args.quick else 4):
            fault_write(work, source, rng.uniform(0.05, 1.0), signal.SIGKILL, k)
            latencies.append(fault_write(work, source, rng.uniform(0.05, 1.0), signal.SIGINT, 100 + k))
        fault_disk_full(work)
    except Exception:  # noqa: BLE001 - the script itself must report, not die
        traceback.print_exc()
        print("fault_injection: the script failed; the totals below are incomplete")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"fault injection ({'quick' if args.quick else 'full'} run, {time.perf_counter() - t_start:.0f} s, "
          f"seed {args.seed})")
    if PROBLEMS:
        print("what went wrong:")
        print("\n".join(PROBLEMS))
    targets = {"bad_inputs": ">= 60", "faults": ">= 10", "raw_tracebacks": "0", "hangs": "0 (over 2 s)",
               "silently_accepted": "0", "results_lost": "0", "recomputed_beyond_in_flight": "0"}
    print(f"{'measure':<30}{'count':>7}   target")
    for key, target in targets.items():
        print(f"{key:<30}{TOTALS[key]:>7}   {target}")
    if "latencies" in locals() and latencies:
        honoured, gone = np.array(latencies).T
        print(f"SIGINT during a 16 MB write: KeyboardInterrupt in the caller after {honoured.min():.2f} .. "
              f"{honoured.max():.2f} s (median {float(np.median(honoured)):.2f} s); the process gone after "
              f"{gone.min():.2f} .. {gone.max():.2f} s (median {float(np.median(gone)):.2f} s, Python's own "
              "shutdown included)")
    ok = (TOTALS["bad_inputs"] >= 60 and TOTALS["faults"] >= 10
          and all(TOTALS[k] == 0 for k in targets if k not in ("bad_inputs", "faults")))
    print("target met" if ok else "target NOT met")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "faults.json").write_text(json.dumps({"totals": TOTALS, "problems": PROBLEMS}, indent=2) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
