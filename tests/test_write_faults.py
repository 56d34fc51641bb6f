"""Writes under faults: interrupts, kills, a failing disk and the temporary files they leave."""

import os
import resource
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode.files import remove_stale_temps
from chainode.interrupts import deferred_interrupt


def _small_ds():
    scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)
    return cn.to_dataset(cn.solve(scene, method="dp5"))


_BIG = textwrap.dedent("""
    import sys, chainode as cn
    ds = cn.load_dataset(sys.argv[1])
    print("ready", flush=True)
    cn.save_dataset(ds, sys.argv[2], overwrite=True)
    print("saved", flush=True)
""")


@pytest.fixture(scope="module")
def big_file(tmp_path_factory):
    """A 16 MB dataset of noise (it compresses badly, so writing it takes a while)."""
    scene = cn.Scene(cn.Chain.uniform(1000), impact_velocity=0.1, t_end=1e-6, n_out=1000,
                     quantities=("displacement", "velocity"))
    ds = cn.to_dataset(cn.solve(scene, method="dp5"))
    rng = np.random.default_rng(0)
    for q in ("displacement", "velocity"):
        ds[q].values[:] = rng.standard_normal(ds[q].shape)
    return cn.save_dataset(ds, tmp_path_factory.mktemp("big") / "source.nc")


def _start_big_write(tmp_path, source, target):
    script = tmp_path / "big.py"
    script.write_text(_BIG)
    proc = subprocess.Popen([sys.executable, str(script), str(source), str(target)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def _temps(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_ctrl_c_during_a_large_write_stops_it_cleanly(tmp_path, big_file):
    # used to deadlock in xarray's file manager (waiting on a lock until a second Ctrl-C)
    target = tmp_path / "big.nc"
    cn.save_dataset(_small_ds(), target)
    old = target.read_bytes()
    proc = _start_big_write(tmp_path, big_file, target)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=120)       # a deadlock never returns; generous on a loaded machine
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the interrupted write hung")
    if "saved" in out:                                  # the write beat the signal: then the file is complete
        cn.load_dataset(target)
    else:
        assert proc.returncode in (-signal.SIGINT, 1) and "KeyboardInterrupt" in err
        assert target.read_bytes() == old              # the old file, untouched
    assert _temps(tmp_path) == []


def test_sigkill_during_a_write_leaves_a_temp_that_the_next_write_removes(tmp_path, big_file):
    target = tmp_path / "big.nc"
    proc = _start_big_write(tmp_path, big_file, target)
    time.sleep(0.3)
    proc.kill()
    proc.wait()
    assert len(_temps(tmp_path)) >= 1                   # what a SIGKILL leaves (nothing can clean up)
    cn.save_dataset(_small_ds(), target, overwrite=True)
    assert _temps(tmp_path) == []


def test_stale_temps_of_dead_writers_only(tmp_path):
    target = tmp_path / "x.nc"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    from chainode.files import _HOST

    stale = tmp_path / f".x.nc.{_HOST}-{int(dead.stdout)}.abcdefgh.tmp"
    live = tmp_path / f".x.nc.{_HOST}-{os.getppid()}.abcdefgh.tmp"     # a running process (our parent)
    other_host = tmp_path / ".x.nc.elsewhere-1.abcdefgh.tmp"
    other_target = tmp_path / f".y.nc.{_HOST}-{int(dead.stdout)}.abcdefgh.tmp"
    for p in (stale, live, other_host, other_target):
        p.write_text("partial")
    assert remove_stale_temps(target) == [stale]
    assert live.exists() and other_host.exists() and other_target.exists()


def test_a_failing_disk_is_a_write_error_naming_the_path(tmp_path):
    # a file-size limit makes HDF5 fail: it surfaced as a bare "RuntimeError: NetCDF: HDF error"
    target = tmp_path / "x.nc"
    cn.save_dataset(_small_ds(), target)
    old = target.read_bytes()
    scene = cn.Scene(cn.Chain.uniform(50), impact_velocity=0.1, t_end=1e-5, n_out=2000)
    big = cn.to_dataset(cn.solve(scene, method="dp5"))
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (len(old) + 50_000, hard))
    try:
        with pytest.raises(cn.WriteError, match=rf"^path: writing '{target}' failed .*left as it was"):
            cn.save_dataset(big, target, overwrite=True)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)
    assert target.read_bytes() == old and _temps(tmp_path) == []
    assert isinstance(cn.WriteError("x"), OSError)


def test_deferred_interrupt_holds_then_delivers():
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupt("x") as held:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert held.received                        # held, not raised: the body goes on
            reached = True
    assert reached
    with deferred_interrupt("x") as held:               # no interrupt: nothing happens
        held.check()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_chunked_write_is_identical(tmp_path):
    # the interruptible path (dask chunks, a small chunk cache) writes the same file content
    scene = cn.Scene(cn.Chain.uniform(300), impact_velocity=0.1, t_end=1e-5, n_out=2000)
    ds = cn.to_dataset(cn.solve(scene, method="dp5"))
    assert ds["displacement"].nbytes >= 2**22
    path = cn.save_dataset(ds, tmp_path / "x.nc")
    xr.testing.assert_identical(cn.load_dataset(path), ds)
    assert np.array_equal(cn.load_dataset(path)["displacement"].values, ds["displacement"].values)
