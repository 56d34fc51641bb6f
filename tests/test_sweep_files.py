"""Sweep folders and their block files through the file tools (info, validate, load)."""

import pytest
from test_sweep import tiny_spec

import chainode as cn
from chainode.cli import main
from chainode.sweeps import describe_sweep, open_sweep, sweep


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweeps") / "s"
    sweep(tiny_spec(), out, workers=1, progress=False)
    return out


def test_info_and_validate_accept_a_sweep_folder(sweep_dir, capsys):
    assert main(["info", str(sweep_dir)]) == 0
    text = capsys.readouterr().out
    assert "8 of 8 points (3 of 3 blocks)" in text and "8 succeeded, 0 failed" in text
    assert "lam: 4 values, 1 .. 4" in text and "rtol: 2 values, 1e-08 .. 1e-06" in text
    assert main(["validate", str(sweep_dir)]) == 0
    assert "complete chainode sweep (3 blocks, 8 points: 8 succeeded, 0 suspect, 0 failed)" in capsys.readouterr().out


def test_a_block_file_is_named_as_such(sweep_dir, capsys):
    block = sorted(sweep_dir.glob("block_*.nc"))[0]
    with pytest.raises(cn.DataError, match="one block of a chainode sweep"):
        cn.load_dataset(block)
    assert main(["info", str(block)]) == 1
    assert "open the sweep's folder" in capsys.readouterr().err


def test_an_incomplete_sweep_fails_validation_but_is_described(sweep_dir, tmp_path, capsys):
    import shutil

    part = tmp_path / "part"
    shutil.copytree(sweep_dir, part)
    sorted(part.glob("block_*.nc"))[1].unlink()
    assert main(["validate", str(part)]) == 1
    assert "1 of 3 blocks missing" in capsys.readouterr().err
    ds = open_sweep(part, partial=True)
    assert "5 of 8 points (2 of 3 blocks)" in describe_sweep(ds)


def test_bad_arguments_of_the_file_functions_are_named():
    with pytest.raises(ValueError, match="^path"):
        cn.load_sweep_config(None)
    scene = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=1e-5, n_out=3)
    with pytest.raises(ValueError, match="^attrs"):
        cn.to_dataset(cn.solve(scene, method="RK45"), attrs=3)


@pytest.fixture(scope="module")
def lam_sweep_dir(tmp_path_factory):
    from test_sweep import BASE

    out = tmp_path_factory.mktemp("sweeps") / "lam"
    spec = cn.SweepSpec(base={**BASE, "scale_time": True, "rtol": 1e-11}, grid={"lam": [4.0, 1.0, 8.0]},
                        block_size=2, use_symmetry=False)
    sweep(spec, out, workers=1, progress=False)
    return out


def test_a_lam_sweep_is_a_dataset_of_runs(lam_sweep_dir, tmp_path):
    import xarray as xr

    from chainode.sweeps import lam_dataset

    runs = lam_dataset(lam_sweep_dir)
    assert runs["lam"].values.tolist() == [1.0, 4.0, 8.0] and runs["displacement"].dims == ("lam", "time", "bead")
    # the runs are the solves of their scenes, in lam order, and they collapse (Hertz, scaled window)
    again = cn.solve(cn.scene_from_dataset(runs, lam=8.0), method="RK45", rtol=1e-11)
    assert again.displacement == pytest.approx(runs["displacement"].sel(lam=8.0).values, abs=0, rel=0)
    assert float(cn.collapse_residual(runs).max) < 1e-8
    cn.save_dataset(runs, tmp_path / "runs.nc")
    xr.testing.assert_identical(cn.load_dataset(tmp_path / "runs.nc"), runs)


def test_plot_takes_a_lam_sweep_folder(lam_sweep_dir, tmp_path, capsys):
    out = tmp_path / "lam.png"
    assert main(["plot", str(lam_sweep_dir), "--bead", "3", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_a_sweep_of_more_than_lam_is_not_a_dataset_of_runs(sweep_dir):
    from chainode.sweeps import lam_dataset

    with pytest.raises(ValueError, match=r"^ds: only a sweep over lam alone.*\['lam', 'rtol'\]"):
        lam_dataset(sweep_dir)


@pytest.mark.parametrize("bad", [3, None, "no/such/folder"])
def test_lam_dataset_and_describe_sweep_need_a_sweep(bad):
    from chainode.sweeps import lam_dataset

    with pytest.raises(ValueError, match="^(ds|path)"):
        lam_dataset(bad)
    if not isinstance(bad, str):
        with pytest.raises(ValueError, match="^ds"):
            describe_sweep(bad)


# --------------------------------------------------------------------------- compression of the block files
def _block_filters(folder):
    import netCDF4

    out = {}
    for path in sorted(folder.glob("block_*.nc")):
        with netCDF4.Dataset(path) as d:
            out[path.name] = {name: d[name].filters() for name in ("displacement", "velocity", "energy")}
    return out


def _levels(folder):
    """Each block file's zlib level (0: no zlib), checking that every array of a file has the same filters."""
    levels = {}
    for name, filters in _block_filters(folder).items():
        assert all(f["fletcher32"] for f in filters.values()), name          # checksums at every level
        kinds = {(f["zlib"], f["shuffle"], f["complevel"] if f["zlib"] else 0) for f in filters.values()}
        assert len(kinds) == 1, (name, kinds)
        zlib, shuffle, level = kinds.pop()
        assert zlib == shuffle == (level > 0)
        levels[name] = level
    return levels


def test_sweep_blocks_are_uncompressed_by_default_and_read_back_as_a_level_2_sweep(sweep_dir, tmp_path):
    import json

    import xarray as xr
    from test_sweep import drop_timing

    from chainode.encoding import SWEEP_COMPLEVEL

    assert tiny_spec().complevel == SWEEP_COMPLEVEL == 0
    assert set(_levels(sweep_dir).values()) == {0}
    assert json.loads((sweep_dir / "sweep.json").read_text())["complevel"] == 0
    packed = tmp_path / "packed"
    sweep(tiny_spec(complevel=2), packed, workers=1, progress=False)
    assert set(_levels(packed).values()) == {2}
    assert json.loads((packed / "sweep.json").read_text())["complevel"] == 2
    xr.testing.assert_identical(drop_timing(open_sweep(sweep_dir)), drop_timing(open_sweep(packed)))
    # the level is no part of what the sweep computes: the files' record of the sweep is the same
    a, b = (xr.open_dataset(f / "block_000000.nc", engine="netcdf4") for f in (sweep_dir, packed))
    with a, b:
        assert a.attrs["sweep_json"] == b.attrs["sweep_json"] and "complevel" not in a.attrs["sweep_json"]


def test_a_sweep_resumes_at_another_complevel_and_reads_its_mixed_blocks(sweep_dir, tmp_path):
    import json

    import xarray as xr
    from test_sweep import drop_timing

    out = tmp_path / "mixed"
    first = sweep(tiny_spec(complevel=2), out, workers=1, progress=False, max_blocks=1)
    assert not first.complete and _levels(out) == {"block_000000.nc": 2}
    rest = sweep(tiny_spec(), out, workers=1, progress=False)           # the default level, 0
    assert rest.complete and rest.resumed == 3 and rest.computed == 5 and not rest.rejected
    assert _levels(out) == {"block_000000.nc": 2, "block_000001.nc": 0, "block_000002.nc": 0}
    cfg = json.loads((out / "sweep.json").read_text())
    assert cfg["complevel"] == 0 and "complevel" not in cfg["spec"]      # the level of the last run
    xr.testing.assert_identical(drop_timing(open_sweep(out)), drop_timing(open_sweep(sweep_dir)))
    xr.testing.assert_identical(drop_timing(open_sweep(out, chunks={}).load()),
                                drop_timing(open_sweep(sweep_dir)))
    again = sweep(tiny_spec(), out, workers=1, progress=False, complevel=4)   # nothing left: every block kept
    assert again.resumed == 8 and again.computed == 0 and not again.rejected
    assert json.loads((out / "sweep.json").read_text())["complevel"] == 4
    assert main(["validate", str(out)]) == 0


@pytest.mark.parametrize("bad", [-1, 5, 1.5, True, "2", None])
def test_a_bad_sweep_complevel_is_named(tmp_path, bad):
    with pytest.raises(cn.InputError, match=r"^complevel: expected a whole number from 0 \(no compression\) to 4"):
        tiny_spec(complevel=bad)
    with pytest.raises(cn.InputError, match=r"^complevel: "):
        sweep(tiny_spec(), tmp_path / "s", workers=1, progress=False, complevel=-1 if bad is None else bad)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("text", ["-1", "5", "1.5", "true", "two"])
def test_the_cli_names_a_bad_complevel(tmp_path, capsys, text):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[sweep]\nblock_size = 2\n[base]\nchain = "uniform"\nn_beads = 3\nt_end = 2e-5\nn_out = 3\n'
                   'method = "RK45"\n[grid]\nlam = [1.0, 2.0]\n')
    rc = main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet", "--complevel", text])
    err = capsys.readouterr().err
    if text in ("-1", "5"):             # a whole number out of range: the setting's own check
        assert rc == 1 and "chainode: error: complevel: expected a whole number from 0 (no compression) to 4" in err
    else:                               # not a whole number: a usage error naming the flag, as for --workers
        assert rc == 2 and "argument --complevel: invalid int value" in err
    assert not (tmp_path / "o").exists()
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet",
                 "--complevel", "3"]) == 0
    assert "block files, zlib level 3" in capsys.readouterr().out
    assert set(_levels(tmp_path / "o").values()) == {3}
    cfg.write_text(cfg.read_text().replace("block_size = 2", "block_size = 2\ncomplevel = 1"))
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "p"), "--workers", "1", "--quiet"]) == 0
    assert set(_levels(tmp_path / "p").values()) == {1}
