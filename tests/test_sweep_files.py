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
