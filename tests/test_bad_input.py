"""Bad input found by probing the public API: each case must raise an InputError naming its argument.

Every case is a wrong type (a string, a list of strings, None, a bool), a value out of range, or a
value that used to slip through to numpy, scipy or matplotlib and fail there with an unrelated
message (or not at all). The errors are ValueErrors whose message starts with the argument's name.
"""

import math
import os

import numpy as np
import pytest

import chainode as cn
from chainode.solvers import Result

NAN, INF = math.nan, math.inf


def _small_scene():
    return cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)


def _check(call, name):
    with pytest.raises(ValueError, match=rf"^{name}\b") as info:
        call()
    assert isinstance(info.value, cn.InputError), type(info.value)


# ----------------------------------------------------------------------------- solve options
@pytest.mark.parametrize("method", ["DOP853", "RK45", "LSODA", "Radau"])
def test_scipy_first_step_beyond_window(method):
    # scipy raised its own "`first_step` exceeds bounds." from inside solve_ivp's machinery
    scene = _small_scene()
    _check(lambda: cn.solve(scene, method=method, first_step=2.5), "first_step")


@pytest.mark.parametrize("method", ["cvode-adams", "cvode-bdf"])
def test_cvode_min_step_beyond_window(method):
    # used to start CVODE and come back as a failed, NaN-filled trajectory
    scene = _small_scene()
    _check(lambda: cn.solve(scene, method=method, min_step=1.0, raise_on_failure=False), "min_step")


@pytest.mark.parametrize("value", ["no", 1, None])
def test_solve_raise_on_failure_must_be_bool(value):
    _check(lambda: cn.solve(_small_scene(), method="dp5", raise_on_failure=value), "raise_on_failure")


@pytest.mark.parametrize("method", ["dp5", "DOP853", "RK45", "LSODA", "Radau"])
def test_max_step_that_cannot_reach_the_end(method):
    # 4e7 steps under a cap of 1e7: scipy used to grind through ten million Python-level steps first
    _check(lambda: cn.solve(_small_scene(), method=method, max_step=1e-12), "max_step")
    _check(lambda: cn.solve(_small_scene(), method=method, max_step=1e-7, max_num_steps=10), "max_step")


@pytest.mark.parametrize("active", [False, True])
@pytest.mark.parametrize("dt", [1e-300, 5e-324])
def test_verlet_tiny_step_is_not_one_giant_step(dt, active):
    # the step count per output interval overflowed an integer and became 1: the whole interval in one
    # step, reported as a success; now the run stops on max_num_steps with steps no larger than dt
    traj = cn.solve(_small_scene(), method="verlet", dt=dt, active=active, max_num_steps=1000,
                    raise_on_failure=False)
    assert not traj.success and traj.stats.status == -3 and traj.stats.nsteps == 1000
    assert np.isnan(traj.displacement[1:]).all()


def test_dp5_absolute_tolerance_near_underflow_is_a_flagged_failure():
    # the starting-step estimate divided by a zero step (ZeroDivisionError from the compiled loop)
    traj = cn.solve(_small_scene(), method="dp5", atol=1e-300, raise_on_failure=False)
    assert not traj.success and traj.stats.message.startswith("step size underflow")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")   # scipy and numpy overflow on the way down
@pytest.mark.parametrize("kw", [{"atol": 1e-300}, {"first_step": 5e-324}])
def test_radau_linear_algebra_failure_is_a_failed_run(kw):
    # scipy's sparse LU raised "Factor is exactly singular" straight through solve()
    traj = cn.solve(_small_scene(), method="Radau", raise_on_failure=False, **kw)
    assert not traj.success and traj.stats.status == Result.LINEAR_SOLVER_FAILED
    assert "Radau step failed" in traj.stats.message
    with pytest.raises(cn.SolverError, match="^Radau: Radau step failed"):
        cn.solve(_small_scene(), method="Radau", **kw)


# ----------------------------------------------------------------------------- materials, chains, walls
_NOT_MATERIAL = ["steel", ["a", "b"], None, True, 2.5, NAN, 1j]


@pytest.mark.parametrize("value", _NOT_MATERIAL)
def test_uniform_material_must_be_a_material(value):
    _check(lambda: cn.Chain.uniform(3, material=value), "material")


@pytest.mark.parametrize("value", _NOT_MATERIAL)
def test_container_material_must_be_a_material(value):
    _check(lambda: cn.Chain.container(2, 2, 2, material=value), "material")


@pytest.mark.parametrize("value", [None, True, 2.5, NAN, 1j])
def test_from_beads_materials_not_a_sequence(value):
    _check(lambda: cn.Chain.from_beads([1e-3, 1e-3], value), "materials")


@pytest.mark.parametrize("value", [True, 2.5, 1j])
def test_chain_materials_not_a_sequence(value):
    _check(lambda: cn.Chain(radius=[1e-3, 1e-3], mass=[1.0, 1.0], k=[1e9], p=1.5, materials=value), "materials")


@pytest.mark.parametrize("field,value", [
    ("radius", "abc"), ("radius", {}), ("radius", 1j), ("radius", ["1e-3", "1e-3"]), ("radius", [True, True]),
    ("mass", ["a", "b"]), ("mass", [True, True]),
    ("k", "abc"), ("k", ["a"]), ("k", {}), ("k", 1j), ("k", True), ("k", "1e9"),
    ("p", ["a"]), ("p", {}), ("p", 1j), ("p", "1.5"),
    ("static_force", "1.0"),
])
def test_chain_fields_wrong_types(field, value):
    # these reached numpy's float conversion and raised its ValueError/TypeError, or were accepted
    kw = dict(radius=[1e-3, 1e-3], mass=[1.0, 1.0], k=[1e9], p=1.5)
    kw[field] = value
    _check(lambda: cn.Chain(**kw), field)


@pytest.mark.parametrize("arg,value", [("material_1", "steel"), ("material_1", None), ("material_1", 2.0),
                                       ("material_2", "steel"), ("material_2", [cn.STEEL])])
def test_hertz_constant_materials(arg, value):
    kw = {"material_1": cn.STEEL, arg: value}
    _check(lambda: cn.hertz_constant(1e-3, 1e-3, **kw), arg)


@pytest.mark.parametrize("value", ["", "steel", None, 3, ["same"]])
def test_wall_kind(value):
    _check(lambda: cn.Wall(k=1e9, kind=value), "wall kind")


def test_wall_kinds_of_the_builders_pass():
    for spec in ("same", "rigid", cn.STEEL, 1e10):
        assert cn.Chain.uniform(2, right_wall=spec).right_wall.kind in ("same", "rigid", "material", "given")


@pytest.mark.parametrize("build,name", [
    (lambda: cn.Striker(radius="1e-3", velocity=0.1), "striker radius"),
    (lambda: cn.Striker(radius=1e-3, velocity="fast"), "striker velocity"),
    (lambda: cn.Material("2e11", 0.3, 7800.0), "youngs_modulus"),
    (lambda: cn.two_body_collision(1.0, 1.0, 1.0, "1.5", 1.0), "p"),
    (lambda: cn.Chain.uniform(3, radius="2e-3"), "radius"),
])
def test_numbers_given_as_strings(build, name):
    _check(build, name)


# ----------------------------------------------------------------------------- scenes
@pytest.mark.parametrize("value", [None, True, 3, 2.5, NAN, 1j, ["velocity", None], ["energy", "energy"]])
def test_scene_quantities(value):
    chain = cn.Chain.uniform(3)
    _check(lambda: cn.Scene(chain, quantities=value), "quantities")


@pytest.mark.parametrize("value", [[True, 2], ["1"], ["a", "b"], [None], 3, "12", [[1, 2]], [1.5]])
def test_scene_beads(value):
    chain = cn.Chain.uniform(3)
    _check(lambda: cn.Scene(chain, beads=value), "beads")


def test_scene_beads_whole_floats_and_numpy_ints_still_pass():
    chain = cn.Chain.uniform(3)
    assert cn.Scene(chain, beads=[3.0, np.int64(1)]).beads == (1, 3)


def test_scene_with_unknown_field():
    scene = _small_scene()
    _check(lambda: scene.with_(t_stop=1.0), "t_stop")
    _check(lambda: scene.with_(_times=None), "_times")
    assert scene.with_(n_out=5).times.size == 5


# ----------------------------------------------------------------------------- trajectories
@pytest.fixture(scope="module")
def small_traj():
    return cn.solve(_small_scene(), method="dp5", rtol=1e-8)


@pytest.mark.parametrize("label", [True, "2", None, 1.5, [1, 2], NAN, 99, 0])
def test_bead_series_label(small_traj, label):
    _check(lambda: small_traj.bead_series(label), "label")
    _check(lambda: small_traj.arrival_time(label), "label")


@pytest.mark.parametrize("value", ["a", -1.0, 0.0, NAN, INF, [1e-9]])
def test_arrival_time_threshold(small_traj, value):
    # a negative, zero or NaN threshold used to give NaN ("never arrives") without a word
    _check(lambda: small_traj.arrival_time(2, threshold=value), "threshold")


def test_bead_series_quantity_not_a_string(small_traj):
    _check(lambda: small_traj.bead_series(2, None), "quantity")


# ----------------------------------------------------------------------------- similarity
@pytest.fixture(scope="module")
def small_sweep():
    scene = cn.Scene(cn.Chain.uniform(6, radius=2e-3), impact_velocity=0.1, t_end=6e-5, n_out=61)
    return cn.lambda_sweep(scene, (1, 2, 4), method="dp5", rtol=1e-10)


def test_lambda_sweep_rtol_and_executor():
    scene = _small_scene()
    _check(lambda: cn.lambda_sweep(scene, (1, 2), method="dp5", rtol="1e-8"), "rtol")
    _check(lambda: cn.lambda_sweep(scene, (1, 2), method="dp5", executor=3), "executor")


@pytest.mark.parametrize("lams", [[], [1, -2], [1, 1], [1, NAN], [1, INF], "abc", ["a", "b"], None, [1, 0], 2.0,
                                  [[1, 2]]])
def test_lambda_sweep_bad_lams(lams):
    _check(lambda: cn.lambda_sweep(_small_scene(), lams, method="dp5"), "lams")


def test_collapse_and_fit_with_repeated_lams(small_sweep):
    # a repeated λ used to give a collapse residual of 0 and a least-squares failure deep in LAPACK
    pairs = [small_sweep.pairs()[0], small_sweep.pairs()[0]]
    _check(lambda: cn.collapse_residual(pairs), "sweep")
    _check(lambda: cn.fit_exponents(pairs), "sweep")


@pytest.mark.parametrize("kw,name", [
    ({"beads": ["a"]}, "beads"), ({"beads": []}, "beads"), ({"beads": [None]}, "beads"), ({"beads": 3}, "beads"),
    ({"beads": [1.5]}, "beads"), ({"beads": [99]}, "beads"), ({"start": (1.0,)}, "start"),
    ({"start": "ab"}, "start"), ({"start": (NAN, 0.2)}, "start"), ({"leave_one_out": "x"}, "leave_one_out"),
    ({"window": NAN}, "window"), ({"reference": 5.0}, "reference"),
])
def test_fit_exponents_bad_arguments(small_sweep, kw, name):
    _check(lambda: cn.fit_exponents(small_sweep, **kw), name)


def test_sweep_run_and_loading_ratio(small_sweep):
    _check(lambda: small_sweep.run("a"), "lam")
    _check(lambda: small_sweep.run(3.0), "lam")
    _check(lambda: cn.loading_ratio(None, 0.1), "chain")
    _check(lambda: cn.loading_ratio(cn.Chain.uniform(3), 0.1, contact=True), "contact")


# ----------------------------------------------------------------------------- plots
@pytest.fixture(scope="module")
def small_ds(small_sweep):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    return cn.to_dataset(list(small_sweep.runs), lam=small_sweep.lams)


@pytest.mark.parametrize("bead", [99, 0, True, "2", 1.5, [1, 2], NAN])
def test_plot_bead_not_recorded_or_not_a_label(small_ds, bead):
    import matplotlib.pyplot as plt

    n_figs = len(plt.get_fignums())
    _check(lambda: cn.plot_bead(small_ds, bead), "bead")
    _check(lambda: cn.plot_dataset(small_ds, bead), "bead")
    assert len(plt.get_fignums()) == n_figs          # no figure is left behind by a refused call


@pytest.mark.parametrize("call,name", [
    (lambda ds: cn.plot_spacetime(ds, "a"), "lam"),
    (lambda ds: cn.plot_spacetime(ds, 99.0), "lam"),
    (lambda ds: cn.plot_bead(ds, 2, units="si"), "units"),
    (lambda ds: cn.plot_spacetime(ds, units=None), "units"),
    (lambda ds: cn.plot_dataset(ds, 2, path=3), "path"),
    (lambda ds: cn.plot_dataset(ds, 2, lam=NAN), "lam"),
])
def test_plot_arguments(small_ds, call, name):
    _check(lambda: call(small_ds), name)


# ----------------------------------------------------------------------------- run configurations
@pytest.mark.parametrize("value", [None, 3, ["run.toml"], 2.5])
def test_run_config_wrong_types(value):
    _check(lambda: cn.load_run_config(value), "config")
    _check(lambda: cn.run_from_config(value, write=False), "config")


def test_run_from_config_arguments(tmp_path):
    cfg = {"chain": {"builder": "uniform", "n_beads": 3}, "scene": {"t_end": 3e-5, "n_out": 5},
           "solver": {"method": "dp5"}}
    _check(lambda: cn.run_from_config(cfg, output=3), "output")
    _check(lambda: cn.run_from_config(cfg, output=tmp_path / "r.nc", overwrite="yes"), "overwrite")
    _check(lambda: cn.run_from_config(cfg, write="no"), "write")
    assert not (tmp_path / "r.nc").exists()


# ----------------------------------------------------------------------------- benchmarks and files
@pytest.mark.parametrize("kw,name", [
    ({"methods": ["zzz"]}, "method"),
    ({"methods": "dp5"}, "methods"),
    ({"methods": []}, "methods"),
    ({"settings": {"zzz": [1e-6]}}, "settings"),
    ({"settings": {"RK45": [1e-6]}}, "settings"),          # a method that is not benchmarked
    ({"settings": {"dp5": "a"}}, "settings"),
    ({"settings": {"dp5": [NAN]}}, "settings"),
    ({"settings": {"dp5": []}}, "settings"),
    ({"settings": [1e-6]}, "settings"),
    ({"reference": 3}, "reference"),
    ({"wrong_factor": NAN}, "wrong_factor"),
    ({"collapse_lam": -1.0}, "collapse_lam"),
    ({"collapse_lam": "8"}, "collapse_lam"),
])
def test_work_precision_arguments(kw, name):
    # every case is refused before any solve (the reference alone would take seconds)
    kw = {"methods": ["dp5"], "repeats": 1, "warmup": 0, **kw}
    _check(lambda: cn.work_precision(_small_scene(), **kw), name)


def test_work_precision_scene():
    _check(lambda: cn.work_precision(None, methods=["dp5"]), "scene")


def test_benchmark_point_arguments():
    scene = _small_scene()
    ref = cn.make_reference(scene, methods=["dp5", "DOP853"], rtol=1e-11)
    _check(lambda: cn.benchmark_point(scene, "dp5", None, 1e-6), "reference")
    _check(lambda: cn.benchmark_point(scene, "dp5", ref, "a"), "setting")
    _check(lambda: cn.benchmark_point(scene, "dp5", ref, 1e-6, collapse_lam=1.0), "collapse_lam")


@pytest.mark.parametrize("args,kw,name", [
    (("ab", "cd"), {}, "errors"), (([1e-3], ["x"]), {}, "times"), (([[1e-3]], [[1.0]]), {}, "errors"),
    (([1e-3, 1e-5], [1.0, 2.0]), {"target": NAN}, "target"),
    (([1e-3, 1e-5], [1.0, 2.0]), {"target": -1.0}, "target"),
    (([1e-3, 1e-5], [1.0]), {}, "times"),
])
def test_time_to_error_arguments(args, kw, name):
    _check(lambda: cn.time_to_error(*args, **kw), name)


def test_time_to_error_keeps_failed_points():
    # NaN marks a failed point: allowed, and skipped
    assert cn.time_to_error([1e-3, NAN, 1e-5], [1.0, 5.0, 3.0], target=1e-4) == pytest.approx(
        math.exp(math.log(1.0) + 0.5 * (math.log(3.0) - math.log(1.0))))


def test_benchmark_files_arguments(tmp_path):
    _check(lambda: cn.save_benchmark(None, tmp_path / "b.nc"), "ds")
    _check(lambda: cn.plot_work_precision(None, tmp_path / "wp"), "ds")
    assert not os.listdir(tmp_path)


def test_load_dataset_junk_names_the_path(tmp_path):
    junk = tmp_path / "junk.nc"
    junk.write_text("junk")
    with pytest.raises(cn.DataError, match=r"^path\b"):
        cn.load_dataset(junk)


# ----------------------------------------------------------------------------- hostile-user findings
# Each case below printed a raw Python traceback, hung, or accepted a bad value before.
def _cli(capsys, *argv):
    """Run the command in this process; return (status, stdout, stderr); a traceback would raise here."""
    from chainode.cli import main

    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return status, out, err


_RUN = """\
[chain]
builder = "uniform"
n_beads = 3

[scene]
t_end = 2e-5
n_out = 5

[solver]
method = "dp5"
"""


@pytest.mark.parametrize("wall", [None, "rigid"])
def test_lsoda_on_one_bead(wall):
    # LSODA was handed a band (lband = 3) wider than the 2-entry state: "Unexpected istate" at t = 0
    scene = cn.Scene(cn.Chain.uniform(1, right_wall=wall), impact_velocity=0.1, t_end=1e-4, n_out=9)
    traj = cn.solve(scene, method="LSODA", rtol=1e-10)
    ref = cn.solve(scene, method="DOP853", rtol=1e-12)
    assert traj.success and traj.stats.njac >= 0
    assert np.max(np.abs(traj.displacement - ref.displacement)) <= 1e-6 * np.max(np.abs(ref.displacement))


@pytest.mark.parametrize("kw", [{"n_out": 10**9}, {"n_out": 10**12, "beads": [1]}])
def test_recording_larger_than_memory(kw):
    # np.linspace(…, 10**9) ran into a MemoryError (or swapped the machine) before any check
    _check(lambda: cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, **kw), "n_out")


def test_run_config_not_utf8_or_a_folder(tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(_RUN.encode() + b"# caf\xe9\n")
    _check(lambda: cn.load_run_config(bad), "config")
    _check(lambda: cn.load_run_config(tmp_path), "config")
    status, _, err = _cli(capsys, "run", bad, "--out", tmp_path / "x.nc")
    assert status == 1 and err.startswith("chainode: error: config:") and "UTF-8" in err


def test_run_output_below_a_file(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text(_RUN)
    (tmp_path / "afile").write_text("")
    _check(lambda: cn.run_from_config(cfg, tmp_path / "afile" / "x.nc"), "output.path")
    status, _, err = _cli(capsys, "run", cfg, "--out", tmp_path / "afile" / "x.nc")
    assert status == 1 and "output.path" in err


def test_sweep_out_naming_a_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('[base]\nchain = "uniform"\nn_beads = 3\nt_end = 2e-5\nn_out = 5\n[grid]\nlam = [1.0, 2.0]\n')
    status, _, err = _cli(capsys, "sweep", cfg, "--out", tmp_path / "afile", "--workers", 1)
    assert status == 1 and err.startswith("chainode: error: --out:") and "is a file" in err


@pytest.fixture(scope="module")
def _plot_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plot") / "run.nc"
    scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)
    return cn.save_dataset(cn.to_dataset(cn.solve(scene, method="dp5")), path)


def test_plot_unknown_image_suffix(_plot_file, tmp_path, capsys):
    ds = cn.load_dataset(_plot_file)
    _check(lambda: cn.plot_dataset(ds, 2, tmp_path / "x.unknownext"), "path")
    status, _, err = _cli(capsys, "plot", _plot_file, "--out", tmp_path / "x.unknownext")
    assert status == 1 and err.startswith("chainode: error: --out:") and ".png" in err
    assert not list(tmp_path.iterdir())                        # checked before anything is drawn or written


def _suspect_config(tmp_path):
    # rtol 1e-3 on a striking chain: energy drifts by ~1e-4, far above energy_bound = 1e-12
    cfg = tmp_path / "suspect.toml"
    cfg.write_text(_RUN.replace('method = "dp5"', 'method = "RK45"\nrtol = 1e-3\nenergy_bound = 1e-12'))
    return cfg


def test_run_exits_nonzero_on_a_suspect_result(tmp_path, capsys):
    out = tmp_path / "s.nc"
    with pytest.warns(cn.SuspectResultWarning):
        status, _, err = _cli(capsys, "run", _suspect_config(tmp_path), "--out", out)
    assert status == 1 and "suspect" in err and out.is_file()
    assert int(cn.load_dataset(out)["suspect"][0]) == 1
    cfg = tmp_path / "fine.toml"
    cfg.write_text(_RUN)
    assert _cli(capsys, "run", cfg, "--out", tmp_path / "f.nc")[0] == 0      # and a plausible one exits 0


def test_validate_does_not_count_a_suspect_run_as_succeeded(tmp_path, capsys):
    out = tmp_path / "s.nc"
    with pytest.warns(cn.SuspectResultWarning):
        _cli(capsys, "run", _suspect_config(tmp_path), "--out", out)
    status, text, _ = _cli(capsys, "validate", out)
    assert status == 0 and "0 succeeded, 1 suspect, 0 failed" in text
    cfg = tmp_path / "fine.toml"
    cfg.write_text(_RUN)
    _cli(capsys, "run", cfg, "--out", tmp_path / "f.nc")
    assert "1 succeeded, 0 suspect, 0 failed" in _cli(capsys, "validate", tmp_path / "f.nc")[1]


@pytest.mark.parametrize("scenes", [["x"], [{"chain": {}}], [None], [{"chain": "x", "t_end": "y"}]])
def test_tampered_scene_record_is_a_data_error(_plot_file, tmp_path, capsys, scenes):
    # '"scenes": ["x"]' passed load_dataset and validate, then scene_from_dataset raised AttributeError
    import json

    import xarray as xr

    from chainode.encoding import SCENE_RECORD_ATTR as record  # the attribute holding the scenes

    ds = xr.load_dataset(_plot_file)
    ds.attrs[record] = json.dumps({"lam": [1.0], "scenes": scenes})
    path = tmp_path / "tampered.nc"
    ds.to_netcdf(path)
    for call in (lambda: cn.load_dataset(path), lambda: cn.validate_dataset(ds)):
        with pytest.raises(cn.DataError, match=record):
            call()
    for command in ("validate", "info"):
        status, _, err = _cli(capsys, command, path)
        assert status == 1 and record in err


def test_builder_in_the_working_directory_is_not_imported(tmp_path, monkeypatch):
    # 'module:function' imported a module lying in the working directory (on sys.path under python -m)
    (tmp_path / "stray_builder_mod.py").write_text("import pathlib\npathlib.Path('RAN').write_text('x')\n"
                                                   "def build(params):\n    raise SystemExit\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    from chainode.builders import load_builder

    with pytest.raises(cn.InputError, match=r"^builder: .*not searched.*\./stray_builder_mod\.py:build"):
        load_builder("stray_builder_mod:build")
    assert not (tmp_path / "RAN").exists()
    fn = load_builder("./stray_builder_mod.py:build")             # named explicitly as a file, it loads
    assert callable(fn) and (tmp_path / "RAN").exists()
    for ref, name in (("no_such_registered", "builder"), ("missing.py:f", "builder"), ("a:b:c", "builder"),
                      ("chainode.sweeps:no_such_function", "builder"), (3, "builder")):
        _check(lambda ref=ref: load_builder(ref), name)
