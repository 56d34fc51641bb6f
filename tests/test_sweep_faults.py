"""Sweeps under faults: damaged, foreign and misplaced blocks, kills, interrupts, two runs at once."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import chainode as cn

BASE = {"chain": "uniform", "n_beads": 4, "radius": 2e-3, "t_end": 4e-5, "n_out": 9, "method": "dp5",
        "rtol": 1e-8}


def spec(lams=(1.0, 2.0, 3.0, 4.0), block_size=2, **base):
    return cn.SweepSpec(base={**BASE, **base}, grid={"lam": list(lams)}, block_size=block_size, use_symmetry=False)


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A finished sweep of 4 points in 2 blocks (uncompressed, the default), and its data."""
    out = tmp_path_factory.mktemp("sweeps") / "done"
    cn.sweep(spec(), out, workers=1, progress=False)
    return out, cn.open_sweep(out)


@pytest.fixture(scope="module")
def done_compressed(tmp_path_factory):
    """The same sweep with its blocks compressed at zlib level 2, and its data."""
    out = tmp_path_factory.mktemp("sweeps") / "done2"
    cn.sweep(spec(), out, workers=1, progress=False, complevel=2)
    return out, cn.open_sweep(out)


def _copy(done, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(done[0], out, symlinks=True)
    return out


def _same(out, ref):
    ds = cn.open_sweep(out)
    for q in ("displacement", "velocity", "lam", "point"):
        assert np.array_equal(ds[q].values, ref[q].values)


@pytest.mark.parametrize("complevel", [0, 2])
@pytest.mark.parametrize("damage", ["corrupt", "truncated", "misplaced", "foreign"])
def test_resume_verifies_each_block(done, done_compressed, tmp_path, damage, complevel):
    # a corrupt block counted as done ("resumed 16, computed 0"); a block symlinked in from another
    # sweep was resumed too (lam 8, 16, 4 read where 1, 2, 4 were asked); at either compression level
    if complevel:
        done = done_compressed
    out = _copy(done, tmp_path)
    block = out / "block_000001.nc"
    data = bytearray(block.read_bytes())
    if damage == "corrupt":                          # bytes flipped all through the file: data and metadata
        for i in range(len(data) // 10, 9 * len(data) // 10, 97):
            data[i] ^= 0xFF
        block.write_bytes(bytes(data))
    elif damage == "truncated":
        block.write_bytes(bytes(data[: len(data) // 3]))
    elif damage == "misplaced":
        shutil.copy(out / "block_000000.nc", block)
    else:
        other = tmp_path / "other"
        cn.sweep(spec(lams=(8.0, 16.0, 4.0, 5.0)), other, workers=1, progress=False)
        block.unlink()
        block.symlink_to(other / "block_000001.nc")
    r = cn.sweep(spec(), out, workers=1, progress=False, complevel=complevel)
    assert (r.resumed, r.computed) == (2, 2)
    assert r.rejected == ("block_000001.nc",)
    assert (out / "block_000001.nc.rejected").exists() or (out / "block_000001.nc.rejected").is_symlink()
    _same(out, done[1])
    if damage == "foreign":
        assert (tmp_path / "other" / "block_000001.nc").is_file()      # the other sweep's file is untouched


def test_one_flipped_bit_of_an_uncompressed_block_is_caught_by_its_checksum(done, tmp_path, capsys):
    # uncompressed, a block's numbers lie in the file as they are in memory: only the Fletcher-32 checksum
    # tells one changed bit of them (the file's structure and metadata are intact)
    out = _copy(done, tmp_path)
    block = out / "block_000001.nc"
    data = bytearray(block.read_bytes())
    values = done[1]["velocity"].isel(point=slice(2, 4)).values.tobytes()
    at = data.find(values)
    assert at > 0 and data.find(values, at + 1) == -1          # the velocities of block 1, stored as they are
    data[at + len(values) // 2] ^= 0x01
    block.write_bytes(bytes(data))
    r = cn.sweep(spec(), out, workers=1, progress=False)
    assert (r.resumed, r.computed, r.rejected) == (2, 2, ("block_000001.nc",))
    assert "block_000001.nc is not block 1 of this sweep: it cannot be read" in capsys.readouterr().err
    _same(out, done[1])
    import netCDF4

    with netCDF4.Dataset(out / "block_000001.nc") as d:
        assert d["velocity"].filters()["fletcher32"] and not d["velocity"].filters()["zlib"]   # recomputed as it was


@pytest.mark.parametrize("content", ["[]", "{", '{"format": "chainode-sweep/1"}',
                                     '{"format": "chainode-sweep/1", "n_blocks": "two"}'])
def test_a_malformed_sweep_json_is_a_data_error(done, tmp_path, capsys, content):
    out = _copy(done, tmp_path)
    (out / "sweep.json").write_text(content)
    with pytest.raises(cn.DataError, match=r"sweep\.json"):
        cn.open_sweep(out)
    from chainode.cli import main

    for command in ("info", "validate"):
        assert main([command, str(out)]) == 1
        assert "sweep.json" in capsys.readouterr().err
    with pytest.raises(cn.ChainodeError, match=r"sweep\.json"):
        cn.sweep(spec(), out, workers=1, progress=False)


def test_a_sweep_does_not_resume_across_chainode_versions(done, tmp_path):
    out = _copy(done, tmp_path)
    d = json.loads((out / "sweep.json").read_text())
    d["chainode_version"] = "0.0.1"
    (out / "sweep.json").write_text(json.dumps(d))
    with pytest.raises(cn.InputError, match=rf"^out: .*chainode 0\.0\.1.*{cn.__version__}"):
        cn.sweep(spec(), out, workers=1, progress=False)


def test_one_writer_per_sweep_folder(done, tmp_path):
    from chainode.sweeps.journal import FolderLock  # noqa: I001

    out = _copy(done, tmp_path)
    with FolderLock(out):
        with pytest.raises(cn.InputError, match=rf"^out: another chainode sweep .*process {os.getpid()}"):
            cn.sweep(spec(), out, workers=1, progress=False)
    assert cn.sweep(spec(), out, workers=1, progress=False).resumed == 4     # free again afterwards


@pytest.mark.parametrize("scheduler", ["tcp://127.0.0.1:9", "nonsense"])
def test_unreachable_scheduler_fails_fast(tmp_path, scheduler):
    # Client(address) waited 30 s in silence, then a 21-frame traceback
    t0 = time.perf_counter()
    with pytest.raises(cn.InputError, match=r"^scheduler: "):
        cn.sweep(spec(), tmp_path / "s", scheduler=scheduler, progress=False)
    assert time.perf_counter() - t0 < 25


def test_a_refused_scheduler_address_is_told_by_the_socket_not_by_a_timeout(tmp_path):
    from chainode.sweeps.executors import _probe

    with pytest.raises(cn.InputError, match=r"^scheduler: .*ConnectionRefusedError"):
        _probe("tcp://127.0.0.1:9")
    with pytest.raises(cn.InputError, match=r"^scheduler: 'tcp://host' is not an address of the form"):
        _probe("tcp://host")
    _probe("inproc://whatever")                     # other transports are left to the client


def test_scheduler_of_a_wrong_type(tmp_path):
    with pytest.raises(cn.InputError, match=r"^scheduler: "):
        cn.sweep(spec(), tmp_path / "s", scheduler=object(), progress=False)


@pytest.mark.parametrize("text, name", [
    ("sweep = 3\n", "sweep"),
    ('[base]\nmaterial = { density = 1.0 }\n', "base.material"),
    (b'[base]\nn_beads = 3 # caf\xe9\n', "config"),
])
def test_sweep_config_errors(tmp_path, text, name):
    cfg = tmp_path / "s.toml"
    (cfg.write_bytes if isinstance(text, bytes) else cfg.write_text)(text)
    with pytest.raises(cn.InputError, match=rf"^{name}\b"):
        cn.load_sweep_config(cfg)
    with pytest.raises(cn.InputError, match=r"^config\b"):
        cn.load_sweep_config(tmp_path)


_BUILDER = textwrap.dedent("""
    import os, time
    from chainode.sweeps import scene_from_params

    def build(params):
        with open(os.environ["FAULT_LOG"], "a") as f:
            f.write(f"{os.getpid()} {params['lam']!r}\\n")
        time.sleep(float(os.environ.get("FAULT_DELAY", "0.3")))
        return scene_from_params(params)
""")


def _children(pid):
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _alive(pid):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[-1].split()[0] != "Z"


def _builder_config(tmp_path, n=12, block=4):
    (tmp_path / "slow.py").write_text(_BUILDER)
    lams = ", ".join(f"{1 + 0.25 * i:g}" for i in range(n))
    base = "\n".join(f"{k} = {json.dumps(v)}" for k, v in BASE.items())
    cfg = tmp_path / "slow.toml"
    cfg.write_text(f'[sweep]\nblock_size = {block}\nbuilder = "slow:build"\n\n'
                   f"[base]\n{base}\n\n[grid]\nlam = [{lams}]\n")
    return cfg


def _start(cfg, out, log, delay="0.3"):
    # output to files: orphaned workers would hold a pipe open
    path = os.pathsep.join([str(cfg.parent), os.environ.get("PYTHONPATH", "")])
    return subprocess.Popen([sys.executable, "-m", "chainode", "sweep", str(cfg), "--out", str(out), "--workers", "2"],
                            stdout=open(log.with_suffix(".out"), "w"), stderr=open(log.with_suffix(".err"), "w"),
                            env={**os.environ, "FAULT_LOG": str(log), "FAULT_DELAY": delay, "PYTHONPATH": path})


def _worker_points(log, parent):
    """lam of the points the workers started (the parent builds the first scene once, for the layout)."""
    rows = [line.split() for line in log.read_text().splitlines()] if log.exists() else []
    return {lam for pid, lam in rows if int(pid) != parent}


def _wait_for_lines(log, n, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and len(log.read_text().splitlines()) >= n:
            return
        time.sleep(0.05)
    pytest.fail(f"the sweep did not start {n} points in {timeout} s")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_a_killed_sweep_loses_only_the_points_in_flight(tmp_path, sig):
    # SIGKILL left both pool workers running for 30 s and lost 8 of 12 computed points; SIGINT printed
    # a traceback
    cfg, out, log = _builder_config(tmp_path), tmp_path / "out", tmp_path / "log.txt"
    proc = _start(cfg, out, log)
    _wait_for_lines(log, 7)                          # mid-sweep: the second block of four under way
    workers = _children(proc.pid)
    assert len(workers) >= 2
    proc.send_signal(sig)
    proc.wait(timeout=60)
    err = log.with_suffix(".err").read_text()
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "workers outlived their parent"
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "Traceback" not in err and "interrupted" in err
    started = _worker_points(log, proc.pid)
    log.unlink()
    again = _start(cfg, out, log, delay="0")
    again.wait(timeout=300)
    assert again.returncode == 0, log.with_suffix(".err").read_text()
    recomputed = _worker_points(log, again.pid)
    # in flight: the points submitted and not yet on disk (computing, or back but not yet written: the
    # submission window is two per worker)
    assert len(recomputed & started) <= 4
    assert len(cn.open_sweep(out)["point"]) == 12


# ----------------------------------------------------------------------------- solver options (the solver base)
_SMALL = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)


@pytest.mark.parametrize("rtol", ["garbage", -1.0, float("nan"), None])
def test_verlet_checks_rtol_like_every_method(rtol):
    # rtol='garbage' was ignored by Verlet where every other method rejects it
    with pytest.raises(cn.InputError, match="^rtol"):
        cn.solve(_SMALL, method="verlet", rtol=rtol)


def test_verlet_reports_the_step_it_took():
    # a dt larger than the output spacing (5e-6 s) is cut to land on the output times; stats said 1e-5
    traj = cn.solve(_SMALL, method="verlet", dt=1e-5, energy_bound=None)
    spacing = _SMALL.times[1] - _SMALL.times[0]
    x = traj.stats.extra
    assert x["dt_requested"] == 1e-5 and x["dt_clipped"] and x["dt"] == pytest.approx(spacing, rel=1e-12)
    assert traj.stats.nsteps == _SMALL.times.size - 1
    fine = cn.solve(_SMALL, method="verlet", dt=spacing / 4.5, energy_bound=None).stats.extra
    assert not fine["dt_clipped"] or fine["dt"] < fine["dt_requested"]
    assert fine["dt"] == pytest.approx(spacing / 5, rel=1e-12)            # ceil(4.5) = 5 equal steps


@pytest.mark.parametrize("method", ["cvode-adams", "cvode-bdf"])
def test_cvode_max_step_is_checked_up_front(method):
    # max_step = 1e-13 ran 10 s before CV_TOO_MUCH_WORK
    t0 = time.perf_counter()
    with pytest.raises(cn.InputError, match="^max_step"):
        cn.solve(_SMALL, method=method, max_step=1e-13)
    assert time.perf_counter() - t0 < 5


def test_a_stray_file_in_the_points_folder_is_not_taken_for_a_point(tmp_path):
    """``point_².npz`` looks like a point's file to ``str.isdigit`` but is none: the journal skips it
    (it used to raise a ValueError from ``int``), and still finds a real one."""
    from chainode.sweeps.journal import POINTS_DIR, PointJournal

    folder = tmp_path / "s"
    (folder / POINTS_DIR).mkdir(parents=True)
    (folder / POINTS_DIR / "point_\u00b2.npz").write_bytes(b"")
    (folder / POINTS_DIR / "point_12.npz").write_bytes(b"")
    journal = PointJournal(folder, "digest")
    assert journal._files == {12}


def test_the_journals_fingerprint_is_that_of_the_configurations_text_as_earlier_releases_took_it():
    """The journal is keyed by the digest of the text every block file holds (sweep_text): the same digest
    earlier releases took of the resolved configuration, so a sweep they left half done still resumes from
    its journal."""
    import hashlib

    from chainode.sweeps.journal import spec_digest
    from chainode.sweeps.store import sweep_text

    spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 3, "t_end": 2e-5, "n_out": 3, "beads": [1, 3]},
                        grid={"lam": [1.0, 2.0], "static_force": [0.0, 0.5]}, block_size=2)
    earlier = hashlib.sha256(json.dumps(spec.identity(), sort_keys=True, default=str).encode()).hexdigest()[:16]
    assert spec_digest(sweep_text(spec)) == earlier
    assert spec_digest(sweep_text(cn.SweepSpec.from_dict({**spec.to_dict(), "block_size": 1}))) != earlier


def test_a_sweep_runs_on_a_pool_of_another_start_method(tmp_path):
    # a fork server's workers are its children, not the sweep's (the default start method on Linux from
    # Python 3.14): they must still see the sweep alive, and get its spec handed to them at start
    code = textwrap.dedent(f"""
        import multiprocessing, sys
        multiprocessing.set_start_method("forkserver")
        from chainode.sweeps import SweepSpec, sweep
        spec = SweepSpec(base={{"chain": "uniform", "n_beads": 4, "t_end": 2e-5, "n_out": 5, "method": "dp5"}},
                         grid={{"v0": [0.1, 0.2, 0.3, 0.4]}}, block_size=1)
        r = sweep(spec, {str(tmp_path / "out")!r}, workers=2, progress=False, use_symmetry=False)
        print(r.complete, r.computed, r.failed)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["True", "4", "0"]
