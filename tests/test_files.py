"""The one atomic writer and the one netCDF encoder: permissions, atomicity, encoding."""

import json
import os
import stat

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode import benchmark as B
from chainode.encoding import netcdf_encoding, read_netcdf, timestamp, write_netcdf
from chainode.files import atomic_path, new_file_mode, write_json, write_text


@pytest.fixture
def umask():
    """Set the process umask for one test, and restore it afterwards."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600), (0o027, 0o640)])
def test_the_writer_honours_the_umask(tmp_path, umask, mask, expected):
    umask(mask)
    assert new_file_mode() == expected
    p = write_text(tmp_path / "a.txt", "x\n")
    assert mode(p) == expected
    assert os.umask(mask) == mask  # reading the umask left it as it was


def test_every_file_the_package_writes_is_group_readable_under_umask_022(tmp_path, umask):
    umask(0o022)
    scene = cn.Scene(cn.Chain.uniform(4), impact_velocity=0.1, t_end=2e-5, n_out=5)
    ds = cn.to_dataset(cn.solve(scene, method="RK45", rtol=1e-6))
    written = [cn.save_dataset(ds, tmp_path / "run.nc")]
    out = tmp_path / "sweep"
    spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 3, "t_end": 2e-5, "n_out": 5, "method": "RK45"},
                        grid={"lam": [1.0, 2.0]}, block_size=1)
    cn.sweep(spec, out, workers=1, progress=False)
    written += sorted(out.iterdir())
    bench = xr.Dataset({"nrhs": (("method",), np.array([10, 20]))}, coords={"method": ["a", "b"]})
    written.append(B.save_benchmark(bench, tmp_path / "bench" / "wp.nc"))
    from chainode.plotting import pyplot, save_figure

    fig, ax = pyplot().subplots()
    ax.plot([0, 1])
    written.append(save_figure(fig, tmp_path / "fig.png"))
    names = {os.path.basename(p) for p in written}
    assert {"run.nc", "sweep.json", "block_000000.nc", "block_000001.nc", "wp.nc", "fig.png"} <= names
    for p in written:
        assert mode(p) == 0o644, (p, oct(mode(p)))
        assert mode(p) & stat.S_IRGRP


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = write_text(tmp_path / "a.txt", "old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_no_clobber_and_bad_paths_name_the_argument(tmp_path):
    target = write_json(tmp_path / "a.json", {"b": 1, "a": [1, 2]})
    assert json.loads(target.read_text()) == {"a": [1, 2], "b": 1}
    with pytest.raises(cn.InputError, match="^overwrite: .* already exists"):
        write_text(target, "new", overwrite=False)
    assert json.loads(target.read_text()) == {"a": [1, 2], "b": 1}
    with pytest.raises(cn.InputError, match="^path: .* is a folder"):
        write_text(tmp_path, "x")
    with pytest.raises(cn.InputError, match="^path: the folder .* does not exist"):
        write_text(tmp_path / "no" / "a.txt", "x")
    with pytest.raises(cn.InputError, match="^path: expected a file name"):
        write_text(3, "x")
    assert write_text(tmp_path / "new" / "a.txt", "x", make_folder=True).read_text() == "x"


def test_a_flat_json_file_has_one_line_per_key_and_the_same_content(tmp_path):
    obj = {"spec": {"points": [{"lam": float(x)} for x in range(1, 400)], "base": {"beads": [1, 28]}},
           "format": 3, "defaults": {"options": {}, "gap": 0.0, "law": None}, "swept": ["lam"]}
    flat = write_json(tmp_path / "flat.json", obj, flat=True).read_text()
    full = write_json(tmp_path / "full.json", obj).read_text()
    assert json.loads(flat) == json.loads(full) == obj
    assert flat.splitlines() == ["{", *[f'  "{k}": {json.dumps(obj[k], sort_keys=True)}' +
                                        ("," if k != "swept" else "") for k in sorted(obj)], "}"]
    assert len(full.splitlines()) > 800 and flat.endswith("}\n")
    assert write_json(tmp_path / "empty.json", {}, flat=True).read_text() == "{}\n"
    for bad in ([1, 2], {1: "a"}):
        with pytest.raises(ValueError, match="^write_json: flat=True writes a mapping with string keys"):
            write_json(tmp_path / "bad.json", bad, flat=True)
    assert not (tmp_path / "bad.json").exists()


def test_the_encoder_compresses_checksums_and_keeps_types(tmp_path):
    ds = xr.Dataset(
        {"energy": (("point", "time"), np.arange(12.0).reshape(3, 4), {"long_name": "e", "units": "J"}),
         "nrhs": (("point",), np.array([1, 2, 3], dtype=np.int64), {"long_name": "n", "units": "1"}),
         "message": (("point",), np.array(["a", "b", "c"], dtype=object), {"long_name": "m"})},
        coords={"point": ("point", np.arange(3)), "time": ("time", np.linspace(0, 1, 4))})
    enc = netcdf_encoding(ds)
    assert enc["energy"]["zlib"] and enc["energy"]["fletcher32"] and enc["energy"]["chunksizes"] == (3, 4)
    assert enc["time"]["_FillValue"] is None and enc["nrhs"]["_FillValue"] is None
    assert "_FillValue" not in enc["energy"]  # float data keeps the NaN fill value of failed runs
    path = write_netcdf(ds, tmp_path / "b.nc")
    back = read_netcdf(path)
    xr.testing.assert_identical(back, ds)
    assert back["nrhs"].dtype == np.int64 and back["energy"].encoding["fletcher32"]
    # a corrupted file is an error that says so, with the caller's remedy
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(cn.DataError, match="cannot be read as netCDF.*; recompute it"):
        read_netcdf(path, remedy="recompute it")


def test_every_netcdf_file_has_the_same_timestamp_format(tmp_path):
    import re

    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", timestamp())
    scene = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=1e-5, n_out=3)
    ds = cn.to_dataset(cn.solve(scene, method="RK45", rtol=1e-6))
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ created by chainode.to_dataset", ds.attrs["history"])


def test_a_write_is_flushed_to_disk_before_and_after_the_rename(tmp_path, monkeypatch):
    """The content is fsync'ed before the rename and the folder after it; CHAINODE_DURABLE=0 skips both."""
    import os

    from chainode import files

    calls = []
    real = os.fsync

    def spy(fd):
        calls.append(os.path.realpath(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else fd)
        return real(fd)

    monkeypatch.setattr(os, "fsync", spy)
    monkeypatch.delenv(files.DURABLE_ENV, raising=False)
    target = tmp_path / "run.txt"
    files.write_text(target, "complete\n")
    assert len(calls) == 2
    if os.path.exists("/proc/self/fd"):
        assert calls[0].endswith(".tmp") and os.path.basename(calls[0]).startswith(".run.txt.")
        assert calls[1] == os.path.realpath(tmp_path)
    calls.clear()
    with files.atomic_path(tmp_path / "scratch.npz", durable=False) as tmp:   # a file whose loss is recomputed
        tmp.write_bytes(b"x")
    assert calls == []
    with pytest.raises(cn.InputError, match="durable: expected True, False or None"):
        with files.atomic_path(tmp_path / "y", durable="no"):
            pass
    monkeypatch.setenv(files.DURABLE_ENV, "0")
    files.write_text(target, "again\n")
    assert calls == [] and target.read_text() == "again\n"


@pytest.mark.parametrize("shape, chunks", [
    ((250, 201, 5), (130, 201, 5)),           # short runs: as many whole runs as 1 MiB holds
    ((250, 201), (250, 201)),                  # every run of a small array in one chunk
    ((8, 201, 140), (4, 201, 140)),            # whole-chain runs (220 kB each): four to a chunk
    ((3, 201, 2000), (1, 201, 2000)),          # a run above 1 MiB: alone, not split
    ((2, 4000, 1000), (1, 524, 1000)),         # a run above CHUNK_BYTES: alone, split along time
])
def test_a_chunk_holds_whole_runs_up_to_a_mebibyte(shape, chunks):
    from chainode.encoding import CHUNK_BYTES, RUN_CHUNK_BYTES

    ds = xr.Dataset({"x": (("point", "time", "bead")[:len(shape)], np.zeros(shape))})
    got = netcdf_encoding(ds)["x"]["chunksizes"]
    assert got == chunks
    n_bytes = 8 * int(np.prod(got))
    whole_runs = got[1:] == shape[1:]
    assert n_bytes <= (RUN_CHUNK_BYTES if whole_runs and got[0] > 1 else CHUNK_BYTES)
    if got[0] < shape[0] and whole_runs:         # one more run would pass the bound
        assert n_bytes + n_bytes // got[0] > RUN_CHUNK_BYTES


def _filters(path, name):
    import netCDF4

    with netCDF4.Dataset(path) as d:
        return d[name].filters(), d[name].chunking()


def test_complevel_zero_writes_no_compression_but_keeps_checksums_and_chunks(tmp_path):
    from chainode.encoding import COMPLEVEL, SWEEP_COMPLEVEL

    assert (COMPLEVEL, SWEEP_COMPLEVEL) == (2, 0)
    ds = xr.Dataset({"energy": (("point", "time"), np.repeat(np.arange(4.0), 4000).reshape(4, 4000))},
                    coords={"point": ("point", np.arange(4)), "time": ("time", np.linspace(0, 1, 4000))})
    enc = netcdf_encoding(ds, 0)["energy"]
    assert not enc["zlib"] and not enc["shuffle"] and enc["fletcher32"] and "complevel" not in enc
    assert enc["chunksizes"] == netcdf_encoding(ds, 2)["energy"]["chunksizes"]
    plain, packed = write_netcdf(ds, tmp_path / "0.nc", complevel=0), write_netcdf(ds, tmp_path / "2.nc")
    (f0, c0), (f2, c2) = _filters(plain, "energy"), _filters(packed, "energy")
    assert (f0["zlib"], f0["shuffle"], f0["fletcher32"]) == (False, False, True)
    assert (f2["zlib"], f2["shuffle"], f2["fletcher32"], f2["complevel"]) == (True, True, True, 2)
    assert c0 == c2 == [4, 4000]
    xr.testing.assert_identical(read_netcdf(plain), read_netcdf(packed))
    assert plain.stat().st_size > 4 * 4000 * 8 > 4 * packed.stat().st_size    # the repeated values compress


@pytest.mark.parametrize("bad", [-1, 5, 1.5, True, "2", None])
def test_a_bad_complevel_is_named_by_every_writer(tmp_path, bad):
    from chainode.encoding import check_complevel

    ds = xr.Dataset({"x": (("point", "time"), np.zeros((2, 3)))})
    message = r"^complevel: expected a whole number from 0 \(no compression\) to 4, got "
    for write in (lambda: check_complevel(bad), lambda: netcdf_encoding(ds, bad),
                  lambda: write_netcdf(ds, tmp_path / "x.nc", complevel=bad)):
        with pytest.raises(cn.InputError, match=message):
            write()
    assert not (tmp_path / "x.nc").exists()
    assert check_complevel(np.int64(3)) == 3 and type(check_complevel(np.int64(3))) is int
