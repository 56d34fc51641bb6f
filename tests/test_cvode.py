"""The SUNDIALS CVODE backend: both paths, statistics, options and failures."""

from pathlib import Path

import numpy as np
import pytest
from conftest import T2, rel_max_error

import chainode as cn
from chainode.solvers import Result, _sundials, cvode

FAST, WHY_NOT = cvode.fast_path_status()
needs_fast = pytest.mark.skipif(not FAST, reason=f"direct SUNDIALS path unavailable: {WHY_NOT}")
PATHS = [pytest.param("ctypes", marks=needs_fast), "sksundae"]
METHODS = ["cvode-adams", "cvode-bdf"]


@pytest.fixture(scope="module")
def short_chain_scene():
    """A 30-bead container (large / small / large), long enough for the wave to cross it."""
    chain = cn.Chain.container(n_left=5, n_middle=20, n_right=5)
    return cn.Scene(chain, impact_velocity=0.2, t_end=0.5 * T2, n_out=51)


@pytest.fixture(scope="module")
def short_ref(short_chain_scene):
    return cn.solve(short_chain_scene, method="DOP853", rtol=1e-13)


def test_methods_are_registered_with_their_options():
    for name in METHODS:
        info = cn.solvers.get_method(name)
        assert info.backend == "cvode" and info.adaptive
        assert {"max_step", "max_order", "first_step", "max_num_steps", "implementation"} <= set(info.options)


@needs_fast
def test_libraries_are_found_next_to_the_installed_sksundae():
    import sksundae

    folder = _sundials.library_dir()
    site = Path(sksundae.__file__).resolve().parent.parent
    assert folder.resolve().parent in (site, site / "sksundae")
    lib = _sundials.load()
    assert lib.version.startswith("7.")


@needs_fast
def test_auto_picks_the_direct_path_and_says_so(short_chain_scene):
    for name, nls in (("cvode-adams", "fixedpoint"), ("cvode-bdf", "newton")):
        s = cn.solve(short_chain_scene, method=name, rtol=1e-8).stats
        assert s.backend == "sundials-ctypes"
        assert s.extra["path"] == "ctypes" and s.extra["nonlinear_solver"] == nls


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("method", METHODS)
def test_error_shrinks_with_tolerance_and_meets_it(short_chain_scene, short_ref, method, path):
    errs = []
    for rtol in (1e-6, 1e-8, 1e-10):
        traj = cn.solve(short_chain_scene, method=method, rtol=rtol, implementation=path)
        assert traj.stats.success
        errs.append(rel_max_error(traj.displacement, short_ref.displacement))
    assert errs[0] > errs[1] > errs[2]
    # multistep global error on this chain stays within ~1e4 rtol; 1e-10 must give < 1e-5
    assert errs[2] < 1e-5


@needs_fast
@pytest.mark.parametrize("method", METHODS)
def test_both_paths_give_the_same_answer(short_chain_scene, method):
    """Newton iteration on both paths runs the very same CVODE steps; fixed point agrees to tolerance."""
    rtol = 1e-9
    fast = cn.solve(short_chain_scene, method=method, rtol=rtol, implementation="ctypes", nonlinear_solver="newton")
    slow = cn.solve(short_chain_scene, method=method, rtol=rtol, implementation="sksundae")
    assert fast.stats.extra["path"] == "ctypes" and slow.stats.extra["path"] == "sksundae"
    assert fast.stats.nrhs == slow.stats.nrhs and fast.stats.njac == slow.stats.njac
    assert rel_max_error(fast.displacement, slow.displacement) < 1e-12
    assert rel_max_error(fast.velocity, slow.velocity) < 1e-12
    if method == "cvode-adams":
        fp = cn.solve(short_chain_scene, method=method, rtol=rtol, implementation="ctypes")
        assert fp.stats.extra["nonlinear_solver"] == "fixedpoint" and fp.stats.njac == 0
        # two answers, each within ~1e4 rtol of the truth on this chain
        assert rel_max_error(fp.displacement, slow.displacement) < 2e4 * rtol


def test_two_body_collision_matches_the_closed_form():
    v = 0.3
    chain = cn.Chain.from_beads([4e-3, 3e-3], cn.STEEL)
    ref = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], 1.5, v)
    scene = cn.Scene(chain, impact_velocity=v, t_end=1.5 * ref["contact_time"], n_out=301,
                     quantities=("velocity", "overlap"))
    for method in METHODS:
        traj = cn.solve(scene, method=method, rtol=1e-11)
        assert np.max(traj.overlap[:, 0]) == pytest.approx(ref["delta_max"], rel=1e-6)
        assert traj.velocity[-1, 0] == pytest.approx(ref["v1_out"], abs=1e-6 * v)
        assert traj.velocity[-1, 1] == pytest.approx(ref["v2_out"], rel=1e-6)


@needs_fast
def test_statistics_of_the_direct_path_are_counted(short_chain_scene):
    a = cn.solve(short_chain_scene, method="cvode-adams", rtol=1e-8).stats
    b = cn.solve(short_chain_scene, method="cvode-bdf", rtol=1e-8).stats
    for s in (a, b):
        x = s.extra
        # chainode's own count of real RHS calls equals CVODE's (the Jacobian is analytic)
        assert s.nrhs == x["cvode_nfe"] + x.get("cvode_nfe_ls", 0)
        assert s.nsteps == x["nsteps"] > 0
        assert s.nreject == x["netf"] + x["ncfn"]
        assert x["nni"] >= s.nsteps and s.wall_time > 0
        assert s.t_reached == pytest.approx(short_chain_scene.t_end, rel=1e-14)
        assert x["flag"] in ("CV_SUCCESS", "CV_TSTOP_RETURN")
    assert a.njac == 0 and a.extra["linear_solver"] is None
    assert b.njac == b.extra["cvode_njev"] > 0 and b.extra["linear_solver"] == "band"


def test_statistics_of_the_sksundae_path(short_chain_scene):
    s = cn.solve(short_chain_scene, method="cvode-bdf", rtol=1e-8, implementation="sksundae").stats
    assert s.backend == "scikit-sundae" and s.extra["nonlinear_solver"] == "newton"
    assert s.nrhs == s.extra["sksundae_nfev"] > 0
    assert s.njac == s.extra["sksundae_njev"] > 0
    assert s.nsteps is None and s.nreject is None   # scikit-sundae does not report them


@pytest.mark.parametrize("path", PATHS)
def test_max_step_and_max_order_are_honoured(short_chain_scene, path):
    h = short_chain_scene.t_end / 10000
    free = cn.solve(short_chain_scene, method="cvode-adams", rtol=1e-6, implementation=path).stats
    capped = cn.solve(short_chain_scene, method="cvode-adams", rtol=1e-6, max_step=h, implementation=path).stats
    assert capped.nrhs > 2 * free.nrhs
    if capped.nsteps is not None:
        assert capped.nsteps >= 10000 > free.nsteps
    low = cn.solve(short_chain_scene, method="cvode-adams", rtol=1e-8, max_order=2, implementation=path).stats
    high = cn.solve(short_chain_scene, method="cvode-adams", rtol=1e-8, implementation=path).stats
    assert low.nrhs > high.nrhs
    if path == "ctypes":
        assert low.extra["last_order"] <= 2 < high.extra["last_order"]


@pytest.mark.parametrize("path", PATHS)
def test_too_many_steps_raises_and_returns_a_padded_partial_trajectory(container_scene, path):
    # the limit is for the whole solve on the direct path, per output interval on scikit-sundae's
    limit = 2000 if path == "ctypes" else 60
    with pytest.raises(cn.SolverError, match="CV_TOO_MUCH_WORK") as info:
        cn.solve(container_scene, method="cvode-adams", rtol=1e-8, max_num_steps=limit, implementation=path)
    err = info.value
    assert 0 < err.t_reached < container_scene.t_end and err.status == Result.MAX_STEPS_REACHED
    traj = cn.solve(container_scene, method="cvode-adams", rtol=1e-8, max_num_steps=limit, implementation=path,
                    raise_on_failure=False)
    s = traj.stats
    assert not s.success and f"max_num_steps = {limit}" in s.message
    assert f"t = {s.t_reached:.6g} s" in s.message
    done = np.flatnonzero(np.all(np.isfinite(traj.displacement), axis=1))
    assert done.size > 1 and np.all(np.diff(done) == 1)              # a prefix of the outputs
    assert np.all(np.isnan(traj.displacement[done[-1] + 1:]))
    assert traj.time[done[-1]] <= s.t_reached
    # the rows reached are those of the unlimited run
    full = cn.solve(container_scene, method="cvode-adams", rtol=1e-8, implementation=path)
    np.testing.assert_allclose(traj.displacement[done], full.displacement[done], rtol=0, atol=1e-15)


@needs_fast
def test_the_step_limit_counts_the_whole_solve(container_scene):
    full = cn.solve(container_scene, method="cvode-adams", rtol=1e-8)
    n = full.stats.nsteps
    ok = cn.solve(container_scene, method="cvode-adams", rtol=1e-8, max_num_steps=n)
    assert ok.stats.success and ok.stats.nsteps == n
    short = cn.solve(container_scene, method="cvode-adams", rtol=1e-8, max_num_steps=n - 50,
                     raise_on_failure=False)
    assert not short.stats.success and short.stats.nsteps == n - 50


@pytest.mark.parametrize("path", PATHS)
def test_repeated_error_test_failures_are_reported(short_chain_scene, path):
    h = short_chain_scene.t_end / 2500
    traj = cn.solve(short_chain_scene, method="cvode-bdf", rtol=1e-12, min_step=h, first_step=h,
                    implementation=path, raise_on_failure=False)
    s = traj.stats
    assert not s.success and s.status == Result.ERROR_TEST_FAILURES and "CV_ERR_FAILURE" in s.message
    assert np.all(np.isnan(traj.displacement[1:])) and np.all(traj.displacement[0] == 0)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.filterwarnings("ignore:invalid value encountered in reduce:RuntimeWarning")   # scikit-sundae's own, on inf
def test_a_nan_from_the_rhs_stops_the_solve_with_a_clear_message(short_chain_scene, path, bad):
    scene = short_chain_scene
    P = scene.kernel_params()
    par = P.par.copy()
    par[12, 0] = bad               # contact 13 (its k) gives NaN (inf) once the wave compresses it
    opts = cvode.parse_options("cvode-adams", {"implementation": path})
    recorded = []
    out = cvode.integrate(P._replace(par=par), scene.initial_state(), scene.t_start, scene.times, scene.t_end,
                          1e-8, cn.solvers.resolve_atol(scene, 1e-8, None), opts,
                          lambda j, y: recorded.append(j))
    assert not out.success and out.flag < 0
    assert "non-finite" in out.message and "RHSFUNC" in out.message
    # the wave reaches contact 13 after a few outputs, not at once, not never
    assert 0 < out.t_reached < scene.t_end
    assert 1 < len(recorded) < scene.times.size and recorded == list(range(len(recorded)))
    assert scene.times[len(recorded) - 1] <= out.t_reached


@pytest.mark.parametrize("opt,value,start", [
    ("max_order", 13, "max_order"),
    ("max_order", 0, "max_order"),
    ("max_order", 2.0, "max_order"),
    ("max_step", -1e-6, "max_step"),
    ("first_step", float("nan"), "first_step"),
    ("min_step", -1.0, "min_step"),
    ("max_num_steps", 0, "max_num_steps"),
    ("nonlinear_solver", "anderson", "nonlinear_solver"),
    ("implementation", "fortran", "implementation"),
    ("lband", 3, "lband"),
])
def test_bad_options_name_the_option(short_chain_scene, opt, value, start):
    with pytest.raises(cn.InputError) as info:
        cn.solve(short_chain_scene, method="cvode-adams", rtol=1e-6, **{opt: value})
    assert str(info.value).startswith(start)


def test_option_combinations_that_cannot_work_are_refused(short_chain_scene):
    with pytest.raises(cn.InputError, match="^max_order: BDF allows a whole number from 1 to 5"):
        cn.solve(short_chain_scene, method="cvode-bdf", max_order=6)
    with pytest.raises(cn.InputError, match="^min_step"):
        cn.solve(short_chain_scene, method="cvode-bdf", min_step=1e-4, max_step=1e-5)
    with pytest.raises(cn.InputError, match="^nonlinear_solver: scikit-sundae offers only Newton"):
        cn.solve(short_chain_scene, method="cvode-adams", implementation="sksundae", nonlinear_solver="fixedpoint")


@pytest.mark.parametrize("path", PATHS)
def test_scalar_and_per_state_atol(short_chain_scene, short_ref, path):
    n = 2 * short_chain_scene.chain.n_beads
    xs, vs = short_chain_scene.characteristic_scales()
    atol = np.empty(n)
    atol[0::2], atol[1::2] = 1e-10 * xs, 1e-10 * vs
    per_state = cn.solve(short_chain_scene, method="cvode-bdf", rtol=1e-10, atol=atol, implementation=path)
    assert per_state.stats.atol is None
    assert rel_max_error(per_state.displacement, short_ref.displacement) < 1e-5
    scalar = cn.solve(short_chain_scene, method="cvode-bdf", rtol=1e-10, atol=1e-10 * xs, implementation=path)
    assert scalar.stats.atol == pytest.approx(1e-10 * xs)
    assert rel_max_error(scalar.displacement, short_ref.displacement) < 1e-5
    with pytest.raises(cn.InputError, match="^atol"):
        cn.solve(short_chain_scene, method="cvode-bdf", atol=np.ones(n - 1))


def test_energy_is_conserved_at_tight_tolerance(container_scene):
    traj = cn.solve(container_scene, method="cvode-adams", rtol=1e-11)
    assert traj.stats.success and traj.energy_error < 1e-8
    p = traj.velocity @ container_scene.chain.mass
    np.testing.assert_allclose(p, p[0], rtol=1e-10)
