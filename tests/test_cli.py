"""The ``chainode`` command as a whole: every subcommand, exit codes, messages, ``python -m chainode``."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import chainode as cn
from chainode.cli import available_studies, main
from chainode.run_config import RunConfig, load_run_config

ROOT = Path(__file__).resolve().parent.parent
PNG = b"\x89PNG\r\n\x1a\n"

SMALL = """\
[chain]
builder = "uniform"
n_beads = 6
radius = 2e-3

[scene]
impact_velocity = 0.1
t_end = 6e-5
n_out = 31

[solver]
method = "DOP853"
rtol = 1e-9

[output]
path = "{path}"
title = "six beads"
"""


def write_config(tmp_path, text=None, name="run.toml", out="run.nc"):
    cfg = tmp_path / name
    cfg.write_text((SMALL if text is None else text).replace("{path}", (tmp_path / out).as_posix()))
    return cfg


def test_version_help_and_usage_errors(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"chainode {cn.__version__}"
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for command in ("container", "info", "validate", "sweep", "run", "study", "plot", "exit status"):
        assert command in text
    assert main([]) == 2                                     # no command: usage on stderr
    assert "usage: chainode" in capsys.readouterr().err
    assert main(["frobnicate"]) == 2
    assert "invalid choice: 'frobnicate'" in capsys.readouterr().err
    assert main(["plot"]) == 2                               # a missing argument
    assert main(["run", "x.toml", "--bogus"]) == 2
    assert "unrecognized arguments: --bogus" in capsys.readouterr().err


def test_run_writes_the_dataset_of_the_configured_scene(tmp_path, capsys):
    cfg = write_config(tmp_path)
    assert main(["run", str(cfg)]) == 0
    out = capsys.readouterr().out
    assert "6 beads" in out and "DOP853" in out and f"wrote      {tmp_path / 'run.nc'}" in out
    ds = cn.load_dataset(tmp_path / "run.nc")
    assert ds.attrs["title"] == "six beads" and ds.attrs["solver_method"] == "DOP853"
    assert ds.attrs["rtol"] == 1e-9 and ds.sizes["lam"] == 1 and ds.sizes["time"] == 31 and ds.sizes["bead"] == 6
    # the same scene solved directly gives the same numbers
    scene = cn.Scene(cn.Chain.uniform(6, radius=2e-3), impact_velocity=0.1, t_end=6e-5, n_out=31)
    direct = cn.solve(scene, method="DOP853", rtol=1e-9)
    np.testing.assert_array_equal(ds.displacement.isel(lam=0).values, direct.displacement)
    assert cn.scene_from_dataset(ds).to_dict() == scene.to_dict()
    # the energy printed is the run's own check
    assert f"relative change {direct.energy_error:.3g}" in out


def test_run_refuses_to_overwrite_unless_asked(tmp_path, capsys):
    cfg = write_config(tmp_path)
    assert main(["run", str(cfg)]) == 0
    capsys.readouterr()
    assert main(["run", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("chainode: error: ") and "exists" in err
    assert main(["run", str(cfg), "--overwrite"]) == 0
    other = tmp_path / "sub" / "other.nc"                  # --out wins; its folder is made
    assert main(["run", str(cfg), "--out", str(other)]) == 0
    cn.validate_dataset(other)


@pytest.mark.parametrize("old, new, named", [
    ("t_end = 6e-5", "t_stop = 6e-5", "scene.t_stop: unknown key; allowed in [scene]: impact_velocity"),
    ("n_beads = 6", "n_beads = 2.5", "chain.n_beads: expected a whole number"),
    ("n_beads = 6", "n_beads = 6\nn_left = 3", "chain.n_left: applies only to chain = 'container'"),
    ("rtol = 1e-9", "rtol = 'tight'", "solver.rtol: expected a number"),
    ("n_out = 31", "n_out = 1", "scene.n_out: expected a whole number >= 2"),
    ('title = "six beads"', "compress = true", "output.compress: unknown key"),
])
def test_run_names_the_bad_key(tmp_path, capsys, old, new, named):
    assert old in SMALL
    text = SMALL.replace(old, new)
    cfg = write_config(tmp_path, text)
    assert main(["run", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"chainode: error: {named}"), err
    assert not (tmp_path / "run.nc").exists()


def test_run_reports_unknown_tables_bad_toml_missing_files_and_output(tmp_path, capsys):
    cfg = write_config(tmp_path, SMALL + "\n[plot]\nbead = 3\n")
    assert main(["run", str(cfg)]) == 1
    assert "plot: unknown table; allowed: chain, scene, solver, output" in capsys.readouterr().err
    cfg = write_config(tmp_path, "[chain\n")
    assert main(["run", str(cfg)]) == 1
    assert "is not valid TOML" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "missing.toml")]) == 1
    assert "config: cannot read" in capsys.readouterr().err
    cfg = write_config(tmp_path, SMALL.split("[output]")[0])
    assert main(["run", str(cfg)]) == 1
    assert "output.path: give the netCDF file" in capsys.readouterr().err
    # a sweep-only key is not a run key, and the error says so by its table
    with pytest.raises(cn.InputError, match=r"^scene\.lam: unknown key"):
        RunConfig.from_dict({"scene": {"lam": 2.0}})


def test_a_failed_solve_is_written_and_exits_1(tmp_path, capsys):
    text = SMALL.replace('method = "DOP853"', 'method = "dp5"\noptions = { max_num_steps = 5 }')
    cfg = write_config(tmp_path, text)
    assert main(["run", str(cfg)]) == 1
    cap = capsys.readouterr()
    assert "FAILED" in cap.out and "max_num_steps" in cap.err
    ds = cn.load_dataset(tmp_path / "run.nc")
    assert int(ds.success.item()) == 0 and "max_num_steps" in str(ds.message.values)
    assert np.isnan(ds.displacement.isel(lam=0, time=-1)).all()


def test_the_example_config_is_the_papers_container():
    cfg = load_run_config(ROOT / "studies" / "run_container.toml")
    scene = cfg.scene()
    expected = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=2.0204e-3, n_out=201)
    assert scene.to_dict() == expected.to_dict()
    assert cfg.solver_settings()["method"] in cn.available_methods()
    raw = tomllib.loads((ROOT / "studies" / "run_container.toml").read_text())
    assert cfg.output == raw["output"]["path"]


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plot")
    scene = cn.Scene(cn.Chain.uniform(12, radius=2e-3), impact_velocity=0.1, t_end=8e-5, n_out=61,
                     beads=[1, 4, 8, 12])
    runs = [cn.solve(scene.with_(impact_velocity=0.1 * lam), method="DOP853", rtol=1e-8) for lam in (1, 2, 4)]
    return cn.save_dataset(cn.to_dataset(runs), folder / "sweep.nc")


def test_plot_draws_a_png(sweep_file, tmp_path, capsys):
    out = tmp_path / "fig.png"
    assert main(["plot", str(sweep_file), "--bead", "4", "--out", str(out), "--lam", "2"]) == 0
    assert out.read_bytes()[:8] == PNG and out.stat().st_size > 10_000
    assert "bead 4 for lam = 1, 2, 4" in capsys.readouterr().out
    # default: next to the file, the middle recorded bead
    assert main(["plot", str(sweep_file)]) == 0
    assert sweep_file.with_suffix(".png").read_bytes()[:8] == PNG
    assert "bead 8" in capsys.readouterr().out


def test_plot_errors_name_the_argument(sweep_file, tmp_path, capsys):
    assert main(["plot", str(sweep_file), "--bead", "5", "--out", str(tmp_path / "x.png")]) == 1
    assert capsys.readouterr().err.startswith("chainode: error: bead: bead 5 was not recorded; recorded beads: 1, 4")
    assert main(["plot", str(sweep_file), "--lam", "3", "--out", str(tmp_path / "x.png")]) == 1
    assert "lam: no run at lam = 3; runs at 1, 2, 4" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "none.nc")]) == 1
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_plot_functions_draw_what_the_dataset_holds(sweep_file):
    import matplotlib.pyplot as plt

    from chainode.plotting import plot_bead, plot_spacetime

    ds = cn.load_dataset(sweep_file)
    ax = plot_bead(ds, 8)
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == ["lam = 1", "lam = 2", "lam = 4"]
    x, y = lines[2].get_data()                     # program units on both axes
    np.testing.assert_allclose(x, cn.PROGRAM_UNITS.from_si(ds.time_phys.sel(lam=4.0).values, "time"))
    np.testing.assert_allclose(y, cn.PROGRAM_UNITS.from_si(ds.displacement.sel(lam=4.0, bead=8).values, "length"))
    plt.close(ax.figure)
    ax = plot_spacetime(ds, 4.0, quantity="displacement")
    mesh = ax.collections[0]
    assert mesh.get_array().size == ds.sizes["time"] * ds.sizes["bead"]
    plt.close(ax.figure)
    with pytest.raises(cn.InputError, match="^quantity: 'force' was not recorded"):
        plot_bead(ds, 8, quantity="force")


def test_study_lists_runs_and_rejects(capfd):
    names = set(available_studies())
    assert {"self_similarity", "precompression", "exponents", "work_precision", "stability"} <= names
    assert main(["study", "--list"]) == 0
    text = capfd.readouterr().out
    assert all(name in text for name in names)
    assert main(["study", "no_such_study"]) == 1
    err = capfd.readouterr().err
    assert err.startswith("chainode: error: study: unknown study 'no_such_study'; available: ")
    assert "self_similarity" in err and "work_precision" in err
    # arguments after the name go to the script: here its own --help, exit status passed back
    assert main(["study", "self-similarity", "--help"]) == 0
    assert "--quick" in capfd.readouterr().out
    assert main(["study", "exponents", "--no-such-option"]) == 2


def test_container_summary(capsys):
    assert main(["container", "--t-end", "6.0612e-4", "--n-out", "121", "--method", "DOP853", "--rtol", "1e-7"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "bead 28 at" in ln)
    t28 = float(line.split("t = ")[1].split()[0])
    assert 0.3 < t28 < 0.45                     # the wave reaches bead 28 at ~0.37 program time units
    assert "wave does not reach bead 140 by the end of the run, t = 0.6 program time units" in out   # 0.6 < 1.39
    assert "nan" not in out


def test_python_m_chainode(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    cfg = write_config(tmp_path)

    def chainode(*args):
        return subprocess.run([sys.executable, "-m", "chainode", *args], capture_output=True, text=True,
                              env=env, cwd=tmp_path, timeout=300)

    r = chainode("run", str(cfg))
    assert r.returncode == 0, r.stderr
    assert chainode("validate", "run.nc").returncode == 0
    info = chainode("info", "run.nc")
    assert info.returncode == 0 and "six beads" in info.stdout
    r = chainode("plot", "run.nc", "--bead", "3")
    assert r.returncode == 0 and (tmp_path / "run.png").read_bytes()[:8] == PNG
    r = chainode("run", str(cfg))                       # exists: a chainode error
    assert r.returncode == 1 and r.stderr.startswith("chainode: error: ")
    r = chainode("run")
    assert r.returncode == 2 and "usage:" in r.stderr
    assert chainode("--version").stdout.strip() == f"chainode {cn.__version__}"


def test_study_without_a_checkout_says_where_it_looked(tmp_path, monkeypatch, capsys):
    import chainode.cli as cli

    monkeypatch.setattr(cli, "__file__", str(tmp_path / "site-packages" / "chainode" / "cli.py"))
    assert main(["study", "exponents"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("chainode: error: study: no studies/ folder next to the package")
    assert str(tmp_path / "site-packages" / "studies") in err


def test_the_console_command_exits_with_mains_status_and_at_once_after_an_interrupt(monkeypatch):
    import chainode.cli as cli

    ended = []
    monkeypatch.setattr(cli.os, "_exit", lambda code: ended.append(code))
    for code in (0, 1, 2):
        monkeypatch.setattr(cli, "main", lambda code=code: code)
        with pytest.raises(SystemExit) as e:
            cli.run()
        assert e.value.code == code and not ended          # an ordinary exit: the interpreter shuts down
    monkeypatch.setattr(cli, "main", lambda: 130)
    with pytest.raises(SystemExit):                         # reached only because the patched _exit returns
        cli.run()
    assert ended == [130]
