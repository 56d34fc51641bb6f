"""The command line as users of other tools expect it: SI options, refusals that name the option,
progress in batch jobs, and Dask clients in sweeps."""

import logging
import os
import sys

import numpy as np
import pytest
from test_cli import SMALL

import chainode as cn
from chainode.cli import main
from chainode.progress import ProgressLines, progress_mode
from chainode.sweeps import SweepSpec, open_sweep, sweep

BASE = {"chain": "uniform", "n_beads": 5, "radius": 4e-3, "t_end": 1.5e-4, "n_out": 11, "method": "RK45",
        "rtol": 1e-8}
SWEEP_TOML = """
[sweep]
block_size = 1
[base]
chain = "uniform"
n_beads = 5
t_end = 1.5e-4
n_out = 11
method = "RK45"
[grid]
lam = [1.0, 2.0, 4.0]
"""
RUN_TOML = SMALL.format(path="run.nc")     # the run configuration of test_cli


def test_container_t_end_is_in_seconds(capsys):
    # 6.0612e-4 s = 0.6 program time units: the wave reaches bead 28 at ~0.37 of them
    assert main(["container", "--t-end", "6.0612e-4", "--n-out", "121", "--method", "DOP853", "--rtol", "1e-7"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "bead 28 at" in ln)
    assert 0.3 < float(line.split("t = ")[1].split()[0]) < 0.45
    # a time in program units (2) is refused, naming the option and the conversion
    assert main(["container", "--t-end", "2"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("chainode: error: --t-end: expected an end time in s") and "--t-end 0.0020204" in err
    assert main(["container", "--t-end=-1e-3"]) == 1
    assert "--t-end" in capsys.readouterr().err


@pytest.mark.parametrize("argv, option", [
    (["--n-out", "-5"], "--n-out"), (["--rtol", "2"], "--rtol"), (["--impact-velocity", "nan"], "--impact-velocity"),
    (["--method", "foo"], "--method"), (["--gap", "-1"], "--gap"), (["--background-damping", "-2"],
                                                                    "--background-damping")])
def test_container_refusals_name_the_option_as_typed(argv, option, capsys):
    """A bad value of ``chainode container`` is refused naming the option, not the Python argument behind it."""
    assert main(["container", *argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"chainode: error: {option}: "), err


def test_run_refusal_names_the_option_and_comes_before_the_solve(tmp_path, capsys, monkeypatch):
    cfg = tmp_path / "run.toml"
    cfg.write_text(RUN_TOML)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(cfg)]) == 0
    before = (tmp_path / "run.nc").stat().st_mtime_ns
    capsys.readouterr()
    import chainode.solvers as solvers

    monkeypatch.setattr(solvers, "solve", lambda *a, **k: pytest.fail("solved before refusing"))
    assert main(["run", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("chainode: error: --overwrite: 'run.nc' already exists; pass --overwrite")
    assert "overwrite=True" not in err
    assert (tmp_path / "run.nc").stat().st_mtime_ns == before
    with pytest.raises(cn.InputError, match=r"^overwrite: .*pass overwrite=True"):       # Python words in Python
        cn.run_from_config(cn.load_run_config(cfg))
    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(cfg), "--overwrite"]) == 0


def test_plot_refuses_to_overwrite_a_figure(tmp_path, capsys):
    scene = cn.Scene(cn.Chain.uniform(6, radius=2e-3), impact_velocity=0.1, t_end=6e-5, n_out=31)
    data = cn.save_dataset(cn.to_dataset(cn.solve(scene, method="DOP853", rtol=1e-8)), tmp_path / "a.nc")
    assert main(["plot", str(data)]) == 0
    png = tmp_path / "a.png"
    first = png.read_bytes()
    png.write_bytes(b"not a figure")
    capsys.readouterr()
    assert main(["plot", str(data)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"chainode: error: --overwrite: {str(png)!r} already exists; pass --overwrite")
    assert png.read_bytes() == b"not a figure"                 # untouched
    assert main(["plot", str(data), "--overwrite"]) == 0
    assert png.read_bytes()[:8] == first[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_progress_options(tmp_path, capsys, caplog):
    """--progress reports where stderr is no terminal (here: captured), --quiet and the default do not."""
    cfg = tmp_path / "lam.toml"
    cfg.write_text(SWEEP_TOML)
    for extra, expect in ((["--progress"], True), (["--quiet"], False), ([], False)):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="chainode.progress"):
            assert main(["sweep", str(cfg), "--out", str(tmp_path / ("o" + "".join(extra))), "--workers", "1",
                         *extra]) == 0
        err = capsys.readouterr().err
        lines = [r.getMessage() for r in caplog.records if r.name == "chainode.progress"]
        lines += [ln for ln in err.splitlines() if ln.startswith("sweep: ")]
        assert "\r" not in err                                   # no redrawn bar in a log
        if expect:
            assert lines[0].startswith("sweep: 0/3 points (0 %)") and lines[-1].startswith("sweep: 3/3 points (100 %)")
        elif extra:                                              # --quiet: nothing, even with logging configured
            assert not lines, lines
        else:                                                    # default: lines only through configured logging
            assert all(r.name == "chainode.progress" for r in caplog.records) and "sweep: " not in err


def test_progress_lines_fall_back_to_stderr_without_logging(capsys, monkeypatch):
    logger = logging.getLogger("chainode.progress")
    monkeypatch.setattr(logger, "hasHandlers", lambda: False)     # a script that configured no logging
    with ProgressLines(2, desc="sweep", unit="point", interval=0) as bar:
        bar.update(2)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("sweep: 0/2 points (0 %)") and err[-1].startswith("sweep: 2/2 points (100 %)")
    with ProgressLines(2, desc="sweep", unit="point", interval=0, fallback=False) as bar:   # progress=None
        bar.update(2)
    assert capsys.readouterr().err == ""


def test_progress_modes_and_logging(caplog, monkeypatch):
    monkeypatch.setattr(sys, "stderr", open(os.devnull, "w"))   # not a terminal
    assert (progress_mode(None), progress_mode(True), progress_mode(False)) == ("log", "lines", "off")
    with pytest.raises(cn.InputError, match="^progress: "):
        progress_mode("yes")
    with caplog.at_level(logging.INFO, logger="chainode.progress"):
        bar = ProgressLines(4, initial=1, desc="sweep", unit="point", interval=3600)
        bar.update(1)                                             # throttled: within the interval
        bar.update(2)                                             # the last: always written
    texts = [r.getMessage() for r in caplog.records if r.name == "chainode.progress"]
    assert texts[0].startswith("sweep: 1/4 points (25 %)") and texts[-1].startswith("sweep: 4/4 points (100 %)")
    assert len(texts) == 2


def test_sweep_on_a_dask_client_given_or_active(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = SweepSpec(base=BASE, grid={"lam": [1.0, 2.0, 4.0]}, block_size=2)
    sweep(spec, tmp_path / "inline", workers=1, progress=False)
    ref = open_sweep(tmp_path / "inline")
    # threads in this process (no sockets): the Client itself as executor, then as the active client
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as client:
        assert sweep(spec, tmp_path / "given", executor=client, progress=False).computed == 3
        before = client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.transition_log))
        assert sweep(spec, tmp_path / "active", progress=False).computed == 3      # no executor: the active one
        after = client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.transition_log))
        assert after > before                                    # the tasks went through the scheduler
    for name in ("given", "active"):
        got = open_sweep(tmp_path / name)
        np.testing.assert_array_equal(got["displacement"].values, ref["displacement"].values)
    with pytest.raises(cn.InputError, match="^executor: expected a concurrent.futures.Executor or a dask"):
        sweep(spec, tmp_path / "bad", executor="tcp://nowhere", progress=False)
