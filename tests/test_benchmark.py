"""The work–precision harness: reference, errors, classes, datasets, charts."""

import math
import warnings

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode import benchmark as B


@pytest.fixture(scope="module")
def tiny():
    """A 12-bead container, half a program time unit: a solve takes milliseconds."""
    scene = cn.Scene(cn.Chain.container(3, 6, 3), impact_velocity=0.2,
                     t_end=cn.PROGRAM_UNITS.to_si(0.5, "time"), n_out=41)
    return scene, B.make_reference(scene, methods=("DOP853", "LSODA"), rtol=1e-12)


def test_reference_methods_agree(tiny):
    scene, ref = tiny
    assert ref.methods == ("DOP853", "LSODA")
    assert 0 < ref.uncertainty < 1e-7
    assert ref.displacement.shape == (41, 12)
    assert ref.scale == pytest.approx(np.max(np.abs(ref.displacement)))


def test_reference_rejects_bad_methods(tiny):
    scene, _ = tiny
    with pytest.raises(cn.InputError, match=r"^methods: give two different"):
        B.make_reference(scene, methods=("RK45", "rk45"))
    if "verlet" in cn.available_methods():
        with pytest.raises(cn.InputError, match=r"^methods: 'verlet' is a fixed-step"):
            B.make_reference(scene, methods=("RK45", "verlet"))


def test_error_shrinks_with_tolerance(tiny):
    scene, ref = tiny
    errs = [B.displacement_error(cn.solve(scene, "RK45", rtol=r), ref) for r in (1e-5, 1e-7, 1e-9)]
    assert errs[0] > errs[1] > errs[2] > 10 * ref.uncertainty


def test_classify():
    assert B.classify(False, False, math.nan, 1e-6) == B.FAILED
    assert B.classify(True, True, 1e-9, 1e-6) == B.SILENTLY_WRONG          # energy check failed
    assert B.classify(True, False, math.inf, 1e-6) == B.SILENTLY_WRONG     # blew up
    assert B.classify(True, False, 1e-1, 1e-8) == B.SILENTLY_WRONG         # 1e7 x what was asked
    assert B.classify(True, False, 1e-1, 1e-8, uncertainty=1e-1) == B.OK  # within the reference's reach
    assert B.classify(True, False, 1e-4, 1e-8) == B.OK                     # 1e4 x: global error, honest
    assert B.classify(True, False, 1e-5, 1e-6) == B.OK
    assert B.classify(True, False, 1.0, math.nan) == B.SILENTLY_WRONG      # fixed step: judged by its error too
    assert B.classify(True, False, math.nan, 1e-6) == B.OK                 # no error measured


def test_time_to_error_interpolates_log_log():
    # time = err^(-1/2) exactly: the interpolation is exact in log-log
    errs = np.array([1e-2, 1e-3, 1e-5, 1e-6])
    times = errs ** -0.5
    assert B.time_to_error(errs, times, 1e-4) == pytest.approx(1e2, rel=1e-12)
    assert B.time_to_error(errs, times, 1e-5) == pytest.approx(10 ** 2.5, rel=1e-12)
    assert math.isnan(B.time_to_error(errs, times, 1e-8))
    # a NaN (failed) point is skipped, not bridged as if it were a point
    assert B.time_to_error([1e-2, np.nan, 1e-6], [1.0, 2.0, 100.0], 1e-4) == pytest.approx(10.0)
    with pytest.raises(cn.InputError, match=r"^times:"):
        B.time_to_error([1e-2], [1.0, 2.0])


def test_point_rejects_bad_repeats(tiny):
    scene, ref = tiny
    with pytest.raises(cn.InputError, match=r"^repeats:"):
        B.benchmark_point(scene, "RK45", ref, 1e-6, repeats=0)
    with pytest.raises(cn.InputError, match=r"^setting:"):
        B.benchmark_point(scene, "RK45", ref, -1.0)


@pytest.mark.skipif("verlet" not in cn.available_methods(), reason="needs the compiled Verlet")
def test_collapse_residual_measures_nothing_for_verlet(tiny):
    """Verlet with dt scaled like time is exactly self-similar: a tiny residual at a large error."""
    scene, ref = tiny
    dt = 0.2 * B.verlet_step_scale(scene)
    traj = cn.solve(scene, "verlet", dt=dt, energy_bound=None)
    assert B.displacement_error(traj, ref) > 1e-4
    assert B.method_collapse_residual(scene, "verlet", 8.0, dt=dt, base=traj) < 1e-10


def test_collapse_residual_needs_the_law():
    chain = cn.Chain.uniform(4, 4e-3, static_force=1.0)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=5e-5, n_out=11)
    assert math.isnan(B.method_collapse_residual(scene, "RK45", 8.0, rtol=1e-6))
    with pytest.raises(cn.InputError, match=r"^lam:"):
        B.method_collapse_residual(scene, "RK45", 1.0)


def test_work_precision_dataset(tiny, tmp_path):
    scene, ref = tiny
    methods = ["RK45", "LSODA"] + (["verlet"] if "verlet" in cn.available_methods() else [])
    h = B.verlet_step_scale(scene)
    settings = {"RK45": (1e-2, 1e-6), "LSODA": (1e-6,), "verlet": (20 * h, 0.05 * h)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # the harness records suspect runs; it must not warn
        ds = B.work_precision(scene, methods, settings, repeats=2, warmup=0, reference=ref, name="tiny")
    assert ds.sizes["method"] == len(methods) and ds.sizes["tolerance"] == 2
    rk = list(ds["method"].values).index("RK45")
    # loose RK45: solver says success, energy check says no -> silently wrong, still a point
    assert ds["run_class"].values[rk, 0] == B.SILENTLY_WRONG and ds["suspect"].values[rk, 0] == 1
    assert np.isfinite(ds["wall_time_median"].values[rk, 0])
    assert ds["run_class"].values[rk, 1] == B.OK
    lo, med, hi = (ds[f"wall_time_{k}"].values[rk, 1] for k in ("min", "median", "max"))
    assert lo <= med <= hi
    assert ds["nrhs"].values[rk, 1] > ds["nrhs"].values[rk, 0] > 0
    # LSODA has a grid of one: the second slot is padding
    ls = list(ds["method"].values).index("LSODA")
    assert ds["run_class"].values[ls, 1] == -1 and np.isnan(ds["rtol"].values[ls, 1])
    if "verlet" in methods:
        v = list(ds["method"].values).index("verlet")
        # a step 20x beyond the limit: failed, with the solver's message, and NaN instead of a point
        assert ds["run_class"].values[v, 0] == B.FAILED and ds["status"].values[v, 0] < 0
        assert "stability" in ds["message"].values[v, 0]
        assert np.isnan(ds["wall_time_median"].values[v, 0]) and np.isnan(ds["displacement_error"].values[v, 0])
        assert np.isnan(ds["rtol"].values[v, 1]) and ds["dt"].values[v, 1] == pytest.approx(0.05 * h)
    # energy deviation series starts at zero and its max is the energy error
    dev = ds["energy_deviation"].values[rk, 1]
    assert dev[0] == 0.0 and np.nanmax(np.abs(dev)) == pytest.approx(ds["energy_error"].values[rk, 1])
    assert ds.attrs["reference_uncertainty"] == ref.uncertainty
    # netCDF round trip
    path = B.save_benchmark(ds, tmp_path / "wp.nc")
    with xr.open_dataset(path) as back:
        back.load()
    xr.testing.assert_identical(back.drop_vars("message"), ds.drop_vars("message"))
    assert list(back["message"].values.ravel()) == list(ds["message"].values.ravel())
    # tables and charts
    md = B.markdown_table(ds)
    assert md.count("\n") == 2 + int((ds["run_class"].values >= 0).sum())
    assert "silently wrong" in md
    table = B.time_to_error_table(ds, 1e-4)
    assert set(table) == set(methods)
    # LSODA's one point reaches 1e-4 (error well below it): its time is that point's median time
    assert ds["displacement_error"].values[ls, 0] < 1e-4
    assert table["LSODA"] == ds["wall_time_median"].values[ls, 0]
    paths = B.plot_work_precision(ds, tmp_path / "wp")
    assert [p.rsplit("_", 1)[1] for p in paths] == ["time.png", "nrhs.png", "tolerance.png", "energy.png"]
    for p in paths:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_benchmark_scenes_are_what_they_say():
    c = B.benchmark_scene("container")
    assert c.chain.n_beads == 140 and c.times.size == 201
    assert c.t_end == pytest.approx(cn.PROGRAM_UNITS.to_si(2.0, "time"))
    s = B.benchmark_scene("stiff", quick=True)
    assert s.chain.mass.max() / s.chain.mass.min() == pytest.approx(B.STIFF_MASS_RATIO)
    p = B.benchmark_scene("precompressed", quick=True)
    assert p.chain.static_force > 0 and p.chain.right_wall is not None
    assert B.benchmark_scene("long").chain.n_beads == 1000
    with pytest.raises(cn.InputError, match=r"^name: unknown benchmark scene"):
        B.benchmark_scene("nope")


# ----------------------------------------------------------------------------- classes and safe tolerances
def test_classify_by_measured_error_for_every_method():
    # fixed step: no rtol, judged by its error against the reference (it fires at 2 %, not at 0.1 %)
    assert B.classify(True, False, 2e-2, math.nan) == B.SILENTLY_WRONG
    assert B.classify(True, False, 1e-3, math.nan) == B.OK
    # a phase error: displacements close, velocities far off
    assert B.classify(True, False, 1e-3, math.nan, velocity_error=0.65) == B.SILENTLY_WRONG
    assert B.classify(True, False, 1e-3, math.nan, velocity_error=0.65, velocity_uncertainty=0.1) == B.OK
    # adaptive: the bar is WRONG_FACTOR x rtol, far tighter than 1e6 x rtol
    assert B.WRONG_FACTOR <= 1e5
    assert B.classify(True, False, 5e-3, 1e-8) == B.SILENTLY_WRONG      # 5e5 x rtol
    assert B.classify(True, False, 6e-4, 1e-8) == B.OK                  # 6e4 x: the container's honest worst
    assert B.classify(True, False, 0.93, 1e-2) == B.SILENTLY_WRONG      # RK45 at rtol 1e-2: no longer by energy alone
    assert B.classify(True, False, 5e-3, 1e-2, error_bound=1e-1) == B.OK


def test_safe_tolerance_is_not_the_lucky_one():
    errors = [1e-3, 5e-5, 2e-4, 3e-5, 1e-5]          # rtol grid loosest first; index 1 passes by luck
    times = [0.01, 0.02, 0.03, 0.04, 0.05]
    assert B.safe_index(errors, 1e-4) == 3
    assert B.time_to_error(errors, times, 1e-4) < 0.02 + 1e-12            # the best point is the lucky one
    assert B.safe_index([1e-3, 1e-4, 1e-5, 1e-6], 2e-4) == 1                # monotone: safe = best grid point
    assert B.safe_index([1e-5, 1e-5, math.nan], 1e-4) is None               # the tightest failed: nothing is safe
    assert B.safe_index([1e-3, 1e-3], 1e-4) is None


def test_time_to_error_summary_on_a_small_benchmark():
    scene = B.benchmark_scene("container", quick=True)
    ds = B.work_precision(scene, ["dp5", "verlet"], {"dp5": [1e-3, 1e-5, 1e-7, 1e-9]}, repeats=1, warmup=0,
                          collapse_lam=None)
    assert "velocity_error" in ds and np.isfinite(ds["velocity_error"].values[0, :4]).all()
    summary = B.time_to_error_summary(ds, 1e-4)
    dp5 = summary["dp5"]
    err = ds["displacement_error"].values[0, :4]
    i = B.safe_index(err, 1e-4)
    assert i is not None and dp5["safe_setting"] == ds["rtol"].values[0, i] and np.all(err[i:] <= 1e-4)
    assert dp5["safe_time"] == ds["wall_time_median"].values[0, i] and np.isfinite(dp5["best_time"])
    # the loose verlet steps are classed by their error, not by their energy alone
    v = list(ds["method"].values).index("verlet")
    bad = ds["displacement_error"].values[v] > B.ERROR_BOUND
    assert np.all(ds["run_class"].values[v][bad] != B.OK)
    assert "max velocity error" in B.markdown_table(ds)


def test_the_work_precision_set_is_the_integrators_of_the_chain():
    """The reduced models take neither a tolerance nor a step: they are not benchmarked (and do not crash the study)."""
    names = B.integrators()
    assert {"dp5", "verlet", "RK45"} <= set(names)
    reduced = [m for m in cn.available_methods() if cn.solvers.get_method(m).backend == "reduced"]
    assert reduced and not set(reduced) & set(names)
    assert all(len(B.default_settings(m, cn.Scene(cn.Chain.uniform(4), impact_velocity=0.1, t_end=1e-5))) > 0
               for m in names)
