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
    assert "complete chainode sweep (3 blocks, 8 points, 8 succeeded)" in capsys.readouterr().out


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
