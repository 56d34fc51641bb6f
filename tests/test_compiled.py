"""Compiled integrators: DP5(4) with PI control ('dp5') and velocity Verlet ('verlet')."""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from conftest import rel_max_error

import chainode as cn
from chainode import kernel
from chainode.solvers import _dopri, compiled


def _quiet_solve(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cn.solve(*args, **kw)


def _smooth_scene(t_out):
    """A precompressed chain hit softly: every contact stays closed, the flow is smooth."""
    chain = cn.Chain.from_beads([3e-3] * 4 + [2e-3] * 4, cn.STEEL, static_force=5.0)
    return cn.Scene(chain, impact_velocity=1e-3, t_end=float(t_out[-1]), t_out=t_out)


# ------------------------------------------------------------------ dp5
@pytest.fixture(scope="module")
def dop853_reference(container_scene):
    return cn.solve(container_scene, method="DOP853", rtol=1e-12)


def test_dp5_agrees_with_dop853_on_the_container_and_converges(container_scene, dop853_reference):
    ref = dop853_reference.displacement
    tight = cn.solve(container_scene, method="dp5", rtol=1e-12)
    loose = _quiet_solve(container_scene, method="dp5", rtol=1e-8)
    e_tight = rel_max_error(tight.displacement, ref)
    e_loose = rel_max_error(loose.displacement, ref)
    assert tight.stats.success and tight.stats.backend == "compiled"
    assert e_tight < 1e-6
    assert e_loose > 30 * e_tight                  # tolerance proportionality: tighter is better
    assert tight.energy_error < 1e-8
    np.testing.assert_allclose(tight.velocity[-1] @ container_scene.chain.mass, 0.2 * container_scene.chain.mass[0],
                               rtol=1e-12)


def test_dp5_statistics_are_consistent_and_close_to_rk45(container_scene):
    a = cn.solve(container_scene, method="dp5", rtol=1e-8)
    b = cn.solve(container_scene, method="RK45", rtol=1e-8)
    s = a.stats
    # 2 RHS calls for the starting step, 6 per attempt (FSAL)
    assert s.nrhs == 2 + 6 * (s.nsteps + s.nreject)
    # the same 5(4) pair and the same error norm: about the same number of steps
    assert 0.7 < s.nsteps / b.stats.nsteps < 1.3
    assert s.t_reached == container_scene.t_end
    assert s.wall_time > 0 and s.status == 0


def test_dp5_two_body_collision():
    chain = cn.Chain.uniform(2, radius=4e-3)
    v = 0.1
    c = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], chain.p[0], v)
    t_c = c["contact_time"]
    scene = cn.Scene(chain, impact_velocity=v, t_end=2 * t_c, t_out=[0.0, 0.5 * t_c, 1.5 * t_c, 2 * t_c],
                     quantities=("displacement", "velocity", "overlap"))
    traj = cn.solve(scene, method="dp5", rtol=1e-11)
    # the largest overlap comes at half the contact time (dense output, not a step end)
    assert traj.overlap[1, 0] == pytest.approx(c["delta_max"], rel=1e-8)
    np.testing.assert_allclose(traj.velocity[2], [c["v1_out"], c["v2_out"]], atol=1e-8 * v)


@pytest.mark.parametrize("where", ["step ends", "inside steps"])
def test_dp5_order_with_fixed_steps(where):
    """With the error test switched off (huge atol) and max_step fixed, the global error
    of the 5th-order solution falls by 2^5 per halving; the dense output inside the steps by ~2^4 or more."""
    base = np.linspace(0.0, 2e-5, 5)
    h = 1e-6
    t_out = base if where == "step ends" else base + np.array([0.0, 0.3, 0.3, 0.3, 0.3]) * h
    scene = _smooth_scene(t_out)
    ref = cn.solve(scene, method="dp5", rtol=1e-13).displacement

    def err(step):
        tr = cn.solve(scene, method="dp5", rtol=0.5, atol=1e3, first_step=step, max_step=step)
        assert tr.stats.nreject == 0
        return np.max(np.abs(tr.displacement - ref))

    ratio = err(h) / err(h / 2)
    if where == "step ends":
        assert 24 < ratio < 48         # order 5 (4 would give 16, 6 would give 64)
    else:
        assert ratio > 14


def test_dp5_too_many_steps_is_a_clear_failure(container_scene):
    with pytest.raises(cn.SolverError, match="max_num_steps = 50") as exc:
        cn.solve(container_scene, method="dp5", max_num_steps=50)
    traj = exc.value.trajectory
    assert exc.value.status == -3 and not traj.success
    assert traj.stats.nsteps == 50
    # the partial trajectory: values up to t_reached, NaN after
    reached = container_scene.times <= traj.stats.t_reached
    assert np.all(np.isfinite(traj.displacement[reached])) and np.all(np.isnan(traj.displacement[~reached]))


def test_dp5_step_underflow_is_reported():
    """At t ~ 1e10 s the roundoff of t (2e-6 s) is larger than the contact time needs."""
    chain = cn.Chain.uniform(3, radius=4e-3)
    scene = cn.Scene(chain, impact_velocity=0.1, t_start=1e10, t_end=1e10 + 1e-4, n_out=3)
    traj = cn.solve(scene, method="dp5", raise_on_failure=False)
    assert not traj.success and traj.stats.status == _dopri.STEP_UNDERFLOW
    assert traj.stats.message.startswith("step size underflow")
    with pytest.raises(cn.SolverError, match="step size underflow"):
        cn.solve(scene, method="dp5")


def test_dp5_options_are_checked(container_scene):
    with pytest.raises(cn.InputError, match="^max_step: must be > 0"):
        cn.solve(container_scene, method="dp5", max_step=-1.0)
    with pytest.raises(cn.InputError, match="^first_step: "):
        cn.solve(container_scene, method="dp5", first_step="soon")
    with pytest.raises(cn.InputError, match="^max_num_steps: "):
        cn.solve(container_scene, method="dp5", max_num_steps=0)
    with pytest.raises(cn.InputError, match="^dt: not an option of method 'dp5'"):
        cn.solve(container_scene, method="dp5", dt=1e-7)


def test_dp5_first_step_is_hairers_guess_or_the_option():
    """The loop starts itself: its first step is initial_step's guess on the fresh work (the same number a
    separate call gives), or first_step as given (at most max_step); a subnormal first_step stays a step."""
    scene = cn.Scene(cn.Chain.uniform(5), impact_velocity=0.2, t_end=4e-5, n_out=5)
    P = scene.kernel_params()
    atol = cn.solvers.resolve_atol(scene, 1e-8, None)
    w = _dopri.new_work(scene.initial_state(), scene.t_start, scene.t_end, 0.0, scene.t_end - scene.t_start)
    from chainode._jit import subnormals_flushed

    with subnormals_flushed():
        guess = _dopri.initial_step(w, 1e-8, atol, P)
    tr = cn.solve(scene, "dp5", rtol=1e-8)
    assert tr.stats.extra["first_step"] == guess and tr.stats.nrhs == 6 * (tr.stats.nsteps + tr.stats.nreject) + 2
    assert cn.solve(scene, "dp5", rtol=1e-8, first_step=1e-9).stats.extra["first_step"] == 1e-9
    assert cn.solve(scene, "dp5", rtol=1e-8, first_step=1e-6, max_step=1e-7).stats.extra["first_step"] == 1e-7
    tiny = cn.solve(scene, "dp5", rtol=1e-8, first_step=5e-324, raise_on_failure=False)
    assert tiny.stats.extra["first_step"] == 5e-324 and tiny.stats.status == _dopri.STEP_UNDERFLOW


def test_max_step_is_honoured(container_scene):
    h = container_scene.t_end / 3000
    traj = cn.solve(container_scene, method="dp5", rtol=1e-6, max_step=h)
    assert traj.stats.nsteps >= 3000
    assert traj.stats.extra["last_step"] <= h * (1 + 1e-12)


# ------------------------------------------------------------------ verlet
def test_verlet_second_order_and_bounded_energy(container_scene):
    scene = container_scene.with_(t_end=container_scene.times[50], n_out=51)   # 0.5 program time units
    ref = cn.solve(scene, method="dp5", rtol=1e-12).displacement
    dt = compiled.default_verlet_step(scene)
    a = cn.solve(scene, method="verlet", dt=dt)
    b = cn.solve(scene, method="verlet", dt=dt / 2)
    ratio = rel_max_error(a.displacement, ref) / rel_max_error(b.displacement, ref)
    assert 3.5 < ratio < 4.5
    assert 3.0 < a.energy_error / b.energy_error < 5.0
    assert a.stats.nrhs == a.stats.nsteps + 1 and a.stats.nreject == 0
    assert math.isnan(a.stats.rtol)


def test_verlet_default_step_is_well_inside_the_stability_limit(container_scene):
    traj = cn.solve(container_scene, method="verlet")
    s = traj.stats
    assert s.success and s.extra["dt_default"]
    # the largest omega_max dt met during the run (actual stiffness) stays far below 2
    assert 0.0 < s.extra["omega_dt_max"] <= 2 * compiled.VERLET_SAFETY
    assert traj.energy_error < 1e-3
    # steps land on the output times: ceil(interval / dt) equal steps per interval
    n_per = math.ceil((container_scene.times[1] - container_scene.times[0]) / s.extra["dt_requested"])
    assert s.nsteps == n_per * (container_scene.times.size - 1)


def test_verlet_beyond_its_stability_limit_fails_and_names_dt(container_scene):
    scene = container_scene.with_(n_out=11)
    dt = 100 * compiled.default_verlet_step(scene)
    traj = cn.solve(scene, method="verlet", dt=dt, raise_on_failure=False)
    s = traj.stats
    assert not s.success and s.status == -4
    assert s.message.startswith("dt: the step") and "stability limit" in s.message
    assert s.extra["omega_dt_max"] >= 2.0
    with pytest.raises(cn.SolverError, match="dt: the step"):
        cn.solve(scene, method="verlet", dt=dt)


def test_verlet_stability_limit_of_a_precompressed_chain_is_checked_at_the_start():
    """Two equal free beads pushed together by F0: omega² = 2 s / m exactly, s the contact stiffness."""
    chain = cn.Chain.uniform(2, radius=4e-3, static_force=3.0)
    s = 1.5 * chain.k[0] * math.sqrt(chain.delta0[0])
    omega = math.sqrt(2 * s / chain.mass[0])
    scene = cn.Scene(chain, impact_velocity=0.0, t_end=100 / omega, n_out=3)
    assert kernel.frequency_bound_sq(np.zeros(4), chain.kernel_params(), np.zeros(1)) == pytest.approx(omega**2)
    ok = cn.solve(scene, method="verlet", dt=1.9 / omega)
    assert ok.success
    bad = cn.solve(scene, method="verlet", dt=2.2 / omega, raise_on_failure=False)   # 23 steps of 2.17/omega
    assert bad.stats.status == -4 and "dt" in bad.stats.message


def test_verlet_is_exactly_self_similar_with_its_default_step():
    lam, p = 8.0, 1.5
    alpha, beta = lam ** (2 / (p + 1)), lam ** ((p - 1) / (p + 1))
    chain = cn.Chain.uniform(12, radius=2e-3)
    T = 1.2e-4
    s1 = cn.Scene(chain, impact_velocity=0.1, t_end=T, n_out=13)
    s8 = cn.Scene(chain, impact_velocity=0.1 * lam, t_end=T / beta, n_out=13)
    dt1, dt8 = compiled.default_verlet_step(s1), compiled.default_verlet_step(s8)
    assert dt8 == pytest.approx(dt1 / beta, rel=1e-13)
    a, b = cn.solve(s1, method="verlet"), cn.solve(s8, method="verlet")
    assert a.stats.nsteps == b.stats.nsteps
    assert rel_max_error(b.displacement / alpha, a.displacement) < 1e-10


def test_verlet_options_and_step_limit(container_scene):
    with pytest.raises(cn.InputError, match="^dt: must be > 0"):
        cn.solve(container_scene, method="verlet", dt=0.0)
    with pytest.raises(cn.InputError, match="^first_step: not an option of method 'verlet'"):
        cn.solve(container_scene, method="verlet", first_step=1e-7)
    traj = cn.solve(container_scene, method="verlet", max_num_steps=100, raise_on_failure=False)
    assert traj.stats.status == -3 and traj.stats.nsteps == 100 and "max_num_steps" in traj.stats.message


# ------------------------------------------------------------------ both
@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_small_output_buffer_gives_identical_results(container_scene, method, monkeypatch):
    """The loops are resumable: refilling a 3-row output buffer changes nothing."""
    scene = container_scene.with_(t_end=container_scene.times[40], n_out=41, beads=[1, 28, 60],
                                  quantities=("displacement", "force"))
    full = cn.solve(scene, method=method)
    monkeypatch.setattr(compiled, "_BUFFER_FLOATS", 3 * 2 * scene.chain.n_beads)
    small = cn.solve(scene, method=method)
    assert small.stats.nsteps == full.stats.nsteps
    np.testing.assert_array_equal(small.displacement, full.displacement)
    np.testing.assert_array_equal(small.force, full.force)
    assert full.displacement.shape == (41, 3) and full.velocity is None


@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_striker_and_walls(method):
    """A striker onto a chain against a rigid wall: energy is kept and the striker bounces back."""
    chain = cn.Chain.uniform(5, radius=3e-3, right_wall="rigid")
    scene = cn.Scene(chain, striker=cn.Striker(radius=3e-3, velocity=0.2), t_end=4e-4, n_out=41)
    traj = cn.solve(scene, method=method, rtol=1e-10) if method == "dp5" else cn.solve(scene, method=method)
    assert traj.success and traj.bead[0] == 0
    assert traj.energy_error < (1e-7 if method == "dp5" else 1e-3)
    assert traj.velocity[-1, 0] < 0


def test_compiled_loops_are_loaded_from_the_cache_in_a_new_process():
    code = ("import chainode as cn\n"
            "from chainode.solvers import _dopri, _verlet\n"
            "s = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=1e-4, n_out=3)\n"
            "cn.solve(s, method='dp5'); cn.solve(s, method='verlet')\n"
            "print(sum(_dopri.advance.stats.cache_hits.values()), sum(_dopri.advance.stats.cache_misses.values()),"
            " sum(_verlet.advance.stats.cache_hits.values()))\n")
    for _ in range(2):   # the first run may have to fill the cache
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    hits, misses, vhits = (int(v) for v in out.stdout.split())
    assert hits >= 1 and misses == 0 and vhits >= 1


def test_the_compiled_loops_flush_subnormal_numbers_and_restore_the_thread_state():
    """Subnormal floats (the super-exponential precursor of a wave) cost ~100 ordinary operations on
    x86: the compiled loops run with them flushed to zero, and the thread's state comes back after."""
    import platform

    from chainode._jit import subnormals_flushed

    tiny = np.array([1e-310])
    x86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686", "x86")
    with subnormals_flushed():
        inside = float((tiny * 0.5)[0])
    assert float((tiny * 0.5)[0]) == 5e-311                  # restored
    assert inside == (0.0 if x86 else 5e-311)
    with pytest.raises(RuntimeError), subnormals_flushed():
        raise RuntimeError("boom")
    assert float((tiny * 0.5)[0]) == 5e-311                  # restored on an exception too
    # a solve leaves the caller's arithmetic alone, and its precursor holds no subnormal value
    scene = cn.Scene(cn.Chain.uniform(40, radius=2e-3), impact_velocity=0.2, t_end=4e-5, n_out=5)
    tr = cn.solve(scene, method="dp5", rtol=1e-10)
    assert float((tiny * 0.5)[0]) == 5e-311
    x = np.abs(tr.displacement[-1])
    assert np.all((x == 0.0) | (x >= np.finfo(float).tiny)) if x86 else True
    assert np.count_nonzero(x) < x.size                       # the wave has not reached the far end
