"""Integrating only the active window of a chain (compiled DP5 and Verlet, option ``active``)."""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from conftest import rel_max_error

import chainode as cn
from chainode import kernel
from chainode.solvers import _active, compiled

D = 8e-3          # bead diameter of Chain.uniform's default radius, m


def _solve(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cn.SuspectResultWarning)
        return cn.solve(*args, **kw)


def _solitary_time(n_beads: float, v_m: float = 0.13) -> float:
    """Time (s) for a solitary wave of peak bead velocity ``v_m`` (m s-1) to cross ``n_beads`` steel beads."""
    chain = cn.Chain.uniform(2)
    c = math.sqrt(chain.k[0] * D**2.5 / chain.mass[0])
    v_s = (16 / 25) ** 0.2 * c**0.8 * v_m**0.2
    return n_beads * D / v_s


# ------------------------------------------------------------------ kernel
@pytest.mark.parametrize("chain", [cn.Chain.container(), cn.Chain.uniform(9, left_wall="rigid", right_wall="same",
                                                                              static_force=2.0)])
def test_rhs_window_is_the_full_rhs_on_the_window(chain):
    P = chain.kernel_params()
    M = chain.n_beads
    rng = np.random.default_rng(3)
    y = np.zeros(2 * M)
    y[0::2] = rng.normal(scale=1e-6, size=M)
    y[1::2] = rng.normal(size=M)
    full = np.empty(2 * M)
    kernel.rhs(y, full, P)
    for lo, hi in [(0, M), (0, 1), (M - 1, M), (2, M - 3)]:
        part = np.full(2 * M, np.nan)
        kernel.rhs_window(y, part, P, lo, hi, max(lo - 1, 0), min(hi, M - 1))
        np.testing.assert_array_equal(part[2 * lo:2 * hi], full[2 * lo:2 * hi])
        assert np.all(np.isnan(part[:2 * lo])) and np.all(np.isnan(part[2 * hi:]))
    # the back contact left out: bead lo feels only its right neighbour
    lo = 3
    part = np.empty(2 * M)
    kernel.rhs_window(y, part, P, lo, M, lo, M - 1)
    f_back = P.k[lo - 1] * max(P.delta0[lo - 1] + y[2 * lo - 2] - y[2 * lo], 0.0) ** P.p[lo - 1]
    assert part[2 * lo + 1] == pytest.approx(full[2 * lo + 1] - f_back * P.inv_mass[lo], rel=1e-12, abs=1e-9)
    w = np.zeros(M - 1)
    assert kernel.frequency_bound_sq_window(y, P, w, 0, M) == kernel.frequency_bound_sq(y, P, w)


# ------------------------------------------------------------------ container
@pytest.fixture(scope="module")
def container_reference(container_scene):
    return cn.solve(container_scene, method="dp5", rtol=1e-12, active=False)


@pytest.mark.parametrize("rtol", [1e-8, 1e-10])
def test_container_active_is_as_accurate_as_full_integration(container_scene, container_reference, rtol):
    ref = container_reference.displacement
    full = _solve(container_scene, method="dp5", rtol=rtol, active=False)
    act = _solve(container_scene, method="dp5", rtol=rtol, active=True)
    e_full, e_act = rel_max_error(full.displacement, ref), rel_max_error(act.displacement, ref)
    assert e_act < 3 * e_full
    assert act.stats.extra["active"] and not full.stats.extra["active"]
    assert act.stats.extra["active_mean"] < container_scene.chain.n_beads
    assert act.energy_error < 3 * full.energy_error


def _per_time(a, b, scale):
    return np.max(np.abs(a - b), axis=1) / scale


def test_container_with_the_chain_norm_takes_the_steps_of_full_integration(container_scene, container_reference):
    """With the full chain's error norm the window changes nothing but the work: until beads
    are frozen the runs agree to roundoff, afterwards they differ by less than full
    integration's own error, at every output time up to the scene's predictability horizon
    (t = 1.5 program units), and past it by less than twice its largest error.

    Past the horizon the two runs' rounding-level differences are amplified like the error
    itself, and the per-time order is luck: measured over rtol = 1e-8 (1 + k 2.3e-16),
    k = 0..5, the per-time ratio (window run against full run, over full run against the
    reference) reached 0.83 at most before t = 1.5 but 0.87–4.1 over the whole run, with the
    serial error-norm sum and with the 8-lane one alike; the ratio of the largest differences
    reached 1.33."""
    rtol = 1e-8
    ref = container_reference.displacement
    scale = np.max(np.abs(ref))
    full = _solve(container_scene, method="dp5", rtol=rtol, active=False)
    act = _solve(container_scene, method="dp5", rtol=rtol, active=True, active_norm="chain")
    early = container_scene.times < cn.PROGRAM_UNITS.to_si(0.6, "time")
    assert rel_max_error(act.displacement[early], full.displacement[early]) < 1e-12
    diff, own = _per_time(act.displacement, full.displacement, scale), _per_time(full.displacement, ref, scale)
    horizon = container_scene.times < cn.PROGRAM_UNITS.to_si(1.5, "time")
    assert np.all(diff[horizon] <= own[horizon])
    assert diff.max() <= 2 * own.max()
    assert abs(act.stats.nsteps - full.stats.nsteps) <= 0.01 * full.stats.nsteps
    assert act.stats.extra["bead_rhs"] < 0.9 * full.stats.nrhs * container_scene.chain.n_beads


def test_verlet_active_is_full_verlet(container_scene):
    full = cn.solve(container_scene, method="verlet", active=False)
    act = cn.solve(container_scene, method="verlet", active=True)
    assert act.stats.nsteps == full.stats.nsteps
    assert rel_max_error(act.displacement, full.displacement) < 1e-9
    assert abs(act.energy_error - full.energy_error) < 1e-9


# ------------------------------------------------------------------ long uniform chain
@pytest.fixture(scope="module")
def uniform_runs():
    """A 1000-bead chain, the wave run over its first ~150 beads; every bead recorded."""
    M = 1000
    scene = cn.Scene(cn.Chain.uniform(M), impact_velocity=0.2, t_end=_solitary_time(150), n_out=11)
    runs = {"ref": cn.solve(scene, method="dp5", rtol=1e-12, active=False)}
    for act in (False, True):
        runs[act] = _solve(scene, method="dp5", rtol=1e-8, active=act)
    return scene, runs


def test_uniform_chain_agrees_with_full_integration(uniform_runs):
    scene, runs = uniform_runs
    ref = runs["ref"]
    e_full = rel_max_error(runs[False].displacement, ref.displacement)
    e_act = rel_max_error(runs[True].displacement, ref.displacement)
    assert e_act < e_full and e_act < 1e3 * 1e-8
    ex = runs[True].stats.extra
    # only a few dozen beads move at a time: the window is a small part of the chain
    assert ex["active_max"] < 0.1 * scene.chain.n_beads and ex["n_freeze"] > 100
    assert ex["bead_rhs"] < 0.05 * runs[False].stats.nrhs * scene.chain.n_beads
    # beads far ahead of the wave: exactly at rest, as in the full integration
    ahead = slice(ex["active_final"][1], None)
    assert np.all(runs[True].displacement[:, ahead] == 0.0) and np.all(runs[False].displacement[:, ahead] == 0.0)


def test_uniform_chain_energy_and_momentum_include_the_inactive_beads(uniform_runs):
    scene, runs = uniform_runs
    act, full = runs[True], runs[False]
    P = scene.kernel_params()
    m = scene.chain.mass
    # the recorded energy is that of the whole chain, frozen and resting beads included
    y = np.empty(2 * scene.chain.n_beads)
    for j in (0, 5, 10):
        y[0::2], y[1::2] = act.displacement[j], act.velocity[j]
        assert act.energy[j] == pytest.approx(kernel.energy(y, P), rel=1e-12)
    assert act.energy[0] == pytest.approx(0.5 * m[0] * 0.2**2, rel=1e-14)
    assert act.energy_error < 2 * full.energy_error
    # frozen beads keep their momentum: the total is exact
    np.testing.assert_allclose(act.velocity @ m, m[0] * 0.2, rtol=1e-12)


def test_accuracy_per_tolerance_does_not_fall_with_the_chain_length():
    """The same wave over its first 100 beads, in chains of 200 and 1000 beads: the active runs
    are the same run (the error is measured where the wave is), full integration's error grows."""
    t_end = _solitary_time(100)
    errors = {}
    for M in (200, 1000):
        scene = cn.Scene(cn.Chain.uniform(M), impact_velocity=0.2, t_end=t_end, n_out=6, beads=list(range(1, 121)))
        ref = cn.solve(scene, method="dp5", rtol=1e-12, active=False).displacement
        for act in (False, True):
            tr = _solve(scene, method="dp5", rtol=1e-8, active=act)
            errors[M, act] = (rel_max_error(tr.displacement, ref), tr.stats.nsteps)
    assert errors[1000, True][1] == pytest.approx(errors[200, True][1], abs=2)
    assert errors[1000, True][0] == pytest.approx(errors[200, True][0], rel=0.05)
    assert errors[1000, False][0] > 1.5 * errors[200, False][0]       # diluted by the resting beads
    assert errors[1000, True][0] < errors[1000, False][0]


# ------------------------------------------------------------------ precompression, walls
def test_precompressed_chain_the_whole_loaded_chain_can_move():
    """Every contact is closed: the window must follow every bead the load couples, as far as
    the full integration moves them at all (numerically, beyond the physical sound front)."""
    chain = cn.Chain.uniform(300, right_wall="same", static_force=1.0)
    c0 = D * math.sqrt(1.5 * chain.k[0] * math.sqrt(chain.delta0[0]) / chain.mass[0])
    scene = cn.Scene(chain, impact_velocity=0.05, t_end=100 * D / c0, n_out=11)
    ref = cn.solve(scene, method="dp5", rtol=1e-12, active=False).displacement
    full = _solve(scene, method="dp5", rtol=1e-8, active=False)
    act = _solve(scene, method="dp5", rtol=1e-8, active=True)
    assert rel_max_error(act.displacement, ref) < 2 * rel_max_error(full.displacement, ref)
    ex = act.stats.extra
    assert ex["n_freeze"] == 0 and ex["active_final"][0] == 0
    moved = np.flatnonzero(np.any(full.displacement != 0.0, axis=0))
    assert ex["active_final"][1] > moved.max()            # every bead the full run moved was integrated
    assert np.all(act.displacement[:, ex["active_final"][1]:] == 0.0)
    v_full = cn.solve(scene, method="verlet", active=False)
    v_act = cn.solve(scene, method="verlet", active=True)
    assert rel_max_error(v_act.displacement, v_full.displacement) < 1e-12


@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_left_wall_and_striker_agree_with_full_integration(method):
    """Bead 1 against a wall is frozen only while it flies away from it; a striker bounces back."""
    kw = {"rtol": 1e-9} if method == "dp5" else {}
    for scene in (cn.Scene(cn.Chain.uniform(150, left_wall="rigid"), impact_velocity=0.2,
                           t_end=_solitary_time(60), n_out=11),
                  cn.Scene(cn.Chain.uniform(150), striker=cn.Striker(radius=2e-3, velocity=0.3),
                           t_end=_solitary_time(60), n_out=11)):
        full = _solve(scene, method=method, active=False, **kw)
        if method == "verlet":
            act = cn.solve(scene, method=method, active=True)
            assert rel_max_error(act.displacement, full.displacement) < 1e-9
            assert rel_max_error(act.velocity, full.velocity) < 1e-8
            continue
        ref = cn.solve(scene, method=method, rtol=1e-12, active=False).displacement
        scale = np.max(np.abs(ref))
        chain_norm = _solve(scene, method=method, active=True, active_norm="chain", **kw)
        assert np.all(_per_time(chain_norm.displacement, full.displacement, scale)
                      <= 0.1 * _per_time(full.displacement, ref, scale) + 1e-14)
        act = _solve(scene, method=method, active=True, **kw)
        assert rel_max_error(act.displacement, ref) < 2 * rel_max_error(full.displacement, ref)
        assert act.stats.extra["n_freeze"] > 0


# ------------------------------------------------------------------ options, loops
def test_active_options_are_checked_and_the_default_follows_the_length(container_scene):
    with pytest.raises(cn.InputError, match="^active: expected True"):
        cn.solve(container_scene, method="dp5", active="yes")
    with pytest.raises(cn.InputError, match="^active_norm: expected 'active'"):
        cn.solve(container_scene, method="dp5", active_norm="max")
    with pytest.raises(cn.InputError, match="^active_norm: not an option of method 'verlet'"):
        cn.solve(container_scene, method="verlet", active_norm="chain")
    short = cn.Scene(cn.Chain.uniform(compiled.ACTIVE_MIN_BEADS - 1), impact_velocity=0.1, t_end=1e-5, n_out=3)
    assert not cn.solve(short, method="dp5").stats.extra["active"]
    long = cn.Scene(cn.Chain.uniform(compiled.ACTIVE_MIN_BEADS), impact_velocity=0.1, t_end=1e-5, n_out=3)
    assert cn.solve(long, method="dp5").stats.extra["active"]


@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_active_loops_resume_with_a_small_output_buffer(container_scene, method, monkeypatch):
    scene = container_scene.with_(t_end=container_scene.times[60], n_out=61, beads=[1, 28, 140])
    a = cn.solve(scene, method=method, active=True)
    monkeypatch.setattr(compiled, "_BUFFER_FLOATS", 3 * 2 * scene.chain.n_beads)
    b = cn.solve(scene, method=method, active=True)
    np.testing.assert_array_equal(a.displacement, b.displacement)
    assert a.stats.extra["bead_rhs"] == b.stats.extra["bead_rhs"]


def test_active_loops_are_loaded_from_the_cache_in_a_new_process():
    code = ("import chainode as cn\n"
            "from chainode.solvers import _active\n"
            "s = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=1e-4, n_out=3)\n"
            "cn.solve(s, method='dp5', active=True); cn.solve(s, method='verlet', active=True)\n"
            "print(sum(_active.advance_dp5.stats.cache_hits.values()),"
            " sum(_active.advance_dp5.stats.cache_misses.values()),"
            " sum(_active.advance_verlet.stats.cache_hits.values()))\n")
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    hits, misses, vhits = (int(v) for v in out.stdout.split())
    assert hits >= 1 and misses == 0 and vhits >= 1


def test_initial_window_covers_the_moving_beads():
    y0 = np.zeros(2 * 50)
    y0[2 * 3 + 1] = 0.1
    assert _active.initial_window(y0) == (0, 4 + _active.GROW)


def test_step_limit_scales_with_the_chain_and_its_message_names_the_value_needed():
    """A traverse takes steps in proportion to M (~15 a bead at rtol 1e-8): the default limit of an
    active run follows the chain's length, and a run stopped by the limit says what it would need."""
    n = 10**6
    assert compiled._step_limit({}, compiled.MAX_NUM_STEPS, True, n) == compiled.ACTIVE_STEPS_PER_BEAD * n
    assert compiled._step_limit({}, compiled.MAX_NUM_STEPS, False, n) == compiled.MAX_NUM_STEPS
    assert compiled._step_limit({"max_num_steps": 50}, 50, True, n) == 50
    scene = cn.Scene(cn.Chain.uniform(600), impact_velocity=0.2, t_end=_solitary_time(100), n_out=3)
    for method in ("dp5", "verlet"):
        tr = cn.solve(scene, method=method, active=True, max_num_steps=500, raise_on_failure=False)
        assert tr.stats.status == int(cn.solvers.Result.MAX_STEPS_REACHED)
        msg = tr.stats.message
        assert msg.startswith("too many steps: max_num_steps = 500 reached at t = ")
        need = int(msg.split("pass max_num_steps=")[1].split(";")[0])
        full = cn.solve(scene, method=method, active=True)
        assert full.stats.success and need > full.stats.nsteps


# ------------------------------------------------------------------ the work buffer
def test_rhs_window_on_a_buffer_is_the_full_rhs_on_the_window():
    """A buffer holding the beads from ``off`` on gives the derivatives the full state gives."""
    chain = cn.Chain.uniform(30, left_wall="rigid", right_wall="same", static_force=2.0,
                             law=cn.ViscoelasticHertz(damping_time=2e-8), background_damping=0.01)
    P = chain.kernel_params()
    M = chain.n_beads
    rng = np.random.default_rng(5)
    y = np.zeros(2 * M + 1)
    y[0:2 * M:2] = rng.normal(scale=1e-6, size=M)
    y[1:2 * M:2] = rng.normal(size=M)
    full = np.empty(2 * M + 1)
    for lo, hi in [(0, 7), (4, 12), (20, M), (0, M)]:
        c_lo, c_hi = max(lo - 1, 0), min(hi, M - 1)
        kernel.rhs_window(y, full, P, lo, hi, c_lo, c_hi)
        off = max(lo - 1, 0)
        end = min(hi + 1, M)
        buf = np.concatenate([y[2 * off:2 * end], y[2 * M:]])
        part = np.full(buf.shape, np.nan)
        kernel.rhs_window(buf, part, P, lo, hi, c_lo, c_hi, off)
        np.testing.assert_array_equal(part[2 * (lo - off):2 * (hi - off)], full[2 * lo:2 * hi])
        assert part[-1] == full[-1]                                   # the dissipated power
        w_full, w_buf = np.zeros(M), np.zeros(M)
        assert (kernel.frequency_bound_sq_window(buf, P, w_buf, lo, hi, off)
                == kernel.frequency_bound_sq_window(y, P, w_full, lo, hi))


def _works(monkeypatch):
    """Every work tuple the compiled runs create (through new_work and the buffer's enlargements)."""
    from chainode.solvers import _dopri, _verlet
    made = []

    def keep(make):
        def wrapped(*args, **kw):
            out = make(*args, **kw)
            made.append(out[0] if isinstance(out, tuple) and not hasattr(out, "_fields") else out)
            return out
        return wrapped

    for mod, name in ((_dopri, "new_work"), (_verlet, "new_work"), (_active, "enlarge_dp5"),
                      (_active, "enlarge_verlet")):
        monkeypatch.setattr(mod, name, keep(getattr(mod, name)))
    return made


@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_work_arrays_of_a_long_chain_span_the_window_not_the_chain(method, monkeypatch):
    """10^5 beads, a wave over its first 3000: the integrator's vectors hold a buffer of a few windows."""
    M = 100_000
    scene = cn.Scene(cn.Chain.uniform(M), impact_velocity=0.2, t_end=_solitary_time(3000), n_out=5,
                     beads=[1, 1500, M])
    made = _works(monkeypatch)
    kw = {"rtol": 1e-8} if method == "dp5" else {}
    tr = _solve(scene, method=method, active=True, **kw)
    ex = tr.stats.extra
    assert tr.stats.success and ex["active_final"][0] > 2500 and ex["buffer_moves"] > 10
    assert ex["buffer_beads"] <= 4 * ex["active_max"] and ex["active_max"] < 30
    assert made
    for w in made:
        sizes = [a.size for a in w if isinstance(a, np.ndarray)]
        assert max(sizes) <= 6 * (2 * ex["buffer_beads"] + 1)      # DP5's stage block: 6 vectors
        assert max(sizes) < 1e-2 * 2 * M


_BUFFER_SCENES = {
    "uniform": lambda: cn.Scene(cn.Chain.uniform(600), impact_velocity=0.2, t_end=_solitary_time(450), n_out=9),
    "reflected": lambda: cn.Scene(cn.Chain.uniform(400, right_wall="rigid"), impact_velocity=0.2,
                                  t_end=_solitary_time(560), n_out=21),
    "damped": lambda: cn.Scene(cn.Chain.uniform(500, background_damping=0.05), impact_velocity=0.2,
                               t_end=_solitary_time(100), n_out=11),
}


@pytest.mark.parametrize("method", ["dp5", "verlet"])
@pytest.mark.parametrize("name", sorted(_BUFFER_SCENES))
def test_a_moving_buffer_gives_the_results_of_a_buffer_spanning_the_chain(name, method, monkeypatch):
    """The window crosses the buffer's ends many times (a buffer of a few beads, moved and enlarged;
    the reflected wave moves it back): the run is the one of a buffer that is the whole chain, bit for bit."""
    scene = _BUFFER_SCENES[name]()
    kw = {"rtol": 1e-8} if method == "dp5" else {}
    monkeypatch.setattr(_active, "BUFFER_MIN", scene.chain.n_beads)
    whole = _solve(scene, method=method, active=True, **kw)
    monkeypatch.setattr(_active, "BUFFER_MIN", 1)
    moved = _solve(scene, method=method, active=True, **kw)
    assert whole.stats.extra["buffer_beads"] == scene.chain.n_beads and whole.stats.extra["buffer_moves"] == 0
    assert moved.stats.extra["buffer_moves"] > 0 and moved.stats.extra["buffer_beads"] < scene.chain.n_beads
    for q in ("displacement", "velocity", "energy", "dissipated"):
        a, b = getattr(whole, q), getattr(moved, q)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    assert whole.stats.nsteps == moved.stats.nsteps and whole.stats.nreject == moved.stats.nreject
    same = ("bead_rhs", "n_freeze", "n_thaw", "n_grow", "n_retry", "active_mean", "active_final")
    assert {k: whole.stats.extra[k] for k in same} == {k: moved.stats.extra[k] for k in same}


def test_the_buffer_of_a_precompressed_chain_becomes_the_chain():
    """The window spreads to every bead of a loaded chain: its buffer is then the chain."""
    chain = cn.Chain.uniform(300, right_wall="same", static_force=1.0)
    c0 = D * math.sqrt(1.5 * chain.k[0] * math.sqrt(chain.delta0[0]) / chain.mass[0])
    scene = cn.Scene(chain, impact_velocity=0.05, t_end=320 * D / c0, n_out=5)
    for method in ("dp5", "verlet"):
        ex = _solve(scene, method=method, active=True).stats.extra
        assert ex["active_final"][1] == chain.n_beads and ex["buffer_beads"] == chain.n_beads


# ------------------------------------------------------- what the call path holds
@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_a_long_chains_solve_holds_no_array_of_the_chain_beyond_its_description(method, monkeypatch):
    """10^5 beads: the peak of what one solve allocates, less the kernel arrays (the chain's description),
    the frozen beads' state (x, v, t per bead) and the output buffer (one row here), stays below a
    bound that one more array of a float per bead (0.8 MB) would exceed: the tolerances, the initial
    state, the checks' bounds and the set-up's temporaries do not span the chain."""
    import tracemalloc

    M = 100_000
    scene = cn.Scene(cn.Chain.uniform(M), impact_velocity=0.2, t_end=_solitary_time(200), n_out=3, beads=[1, M])
    monkeypatch.setattr(compiled, "_BUFFER_FLOATS", 1)
    rows = []
    buffer = compiled._buffer
    monkeypatch.setattr(compiled, "_buffer", lambda *a: rows.append(buffer(*a)) or rows[-1])
    kw = {"rtol": 1e-8} if method == "dp5" else {}
    _solve(cn.Scene(cn.Chain.uniform(600), impact_velocity=0.2, t_end=_solitary_time(20), n_out=3), method=method,
           active=True, **kw)                             # compiled code loaded outside the measure
    rows.clear()
    tracemalloc.start()
    tr = _solve(scene, method=method, active=True, **kw)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert tr.stats.success and tr.stats.extra["active_final"][0] > 100
    P = scene.kernel_params()
    own = sum(a.nbytes for a in P if isinstance(a, np.ndarray)) + 3 * 8 * M + sum(r.nbytes for r in rows)
    assert peak - own < 0.4 * 2**20, (peak - own) / 2**20


def test_the_compact_tolerance_fills_the_buffer_as_the_whole_array_does():
    """The buffer's tolerances from the compact form equal those from the expanded array, at every offset
    the buffer can take (and with the dissipated work's tolerance last)."""
    from chainode.solvers.api import resolve_tolerance

    for chain in (cn.Chain.uniform(300), cn.Chain.uniform(300, background_damping=0.05)):
        scene = cn.Scene(chain, impact_velocity=0.2, t_end=1e-4, n_out=3)
        P = scene.kernel_params()
        tol = resolve_tolerance(scene, 1e-8, None)
        assert tol.compact and tol.values.size == 2 + P.dissipative
        full = tol.expand()
        np.testing.assert_array_equal(full, cn.solvers.resolve_atol(scene, 1e-8, None))
        y0 = kernel.work_state(scene.initial_state(), P)
        a, b = _active.new_active_work(y0, P, tol.values, buffer=16), _active.new_active_work(y0, P, full, buffer=16)
        for off in (0, 1, 57, 284):
            for aw, at in ((a, tol.values), (b, full)):
                aw.iw[_active.OFF] = off
                aw.atol[:] = aw.mvtol[:] = aw.vtol[:] = np.nan
                _active._fill_tolerances(aw, at, P)
            for q in ("atol", "mvtol", "vtol"):
                np.testing.assert_array_equal(getattr(a, q), getattr(b, q))
            np.testing.assert_array_equal(a.atol[:32], full[2 * off:2 * off + 32])
        assert a.atol.size == 32 + P.dissipative


@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_a_moving_buffer_refills_its_tolerances_from_the_compact_form(method, monkeypatch):
    """A buffer of one bead minimum (moved and enlarged many times) with the compact tolerance gives the
    run of the same tolerances given one per state, bit for bit; an uneven per-state atol is read at
    the right beads (its run differs from the uniform one's)."""
    scene = cn.Scene(cn.Chain.uniform(400, right_wall="rigid"), impact_velocity=0.2, t_end=_solitary_time(560),
                     n_out=21)
    monkeypatch.setattr(_active, "BUFFER_MIN", 1)
    kw = {"rtol": 1e-8} if method == "dp5" else {}
    compact = _solve(scene, method=method, active=True, **kw)
    full = _solve(scene, method=method, active=True, atol=cn.solvers.resolve_atol(scene, 1e-8, None), **kw)
    assert compact.stats.extra["buffer_moves"] > 10
    np.testing.assert_array_equal(compact.displacement, full.displacement)
    np.testing.assert_array_equal(compact.velocity, full.velocity)
    assert compact.stats.nsteps == full.stats.nsteps and compact.stats.extra == full.stats.extra
    if method == "dp5":
        a = cn.solvers.resolve_atol(scene, 1e-8, None)
        a[400:] *= 10.0                           # looser past bead 200: only a buffer read right sees it
        uneven = _solve(scene, method=method, active=True, atol=a, **kw)
        assert uneven.stats.nsteps != compact.stats.nsteps
        monkeypatch.setattr(_active, "BUFFER_MIN", 400)
        whole = _solve(scene, method=method, active=True, atol=a, **kw)
        np.testing.assert_array_equal(uneven.displacement, whole.displacement)
        assert uneven.stats.nsteps == whole.stats.nsteps


def test_an_enlarged_dp5_buffer_keeps_the_loop_vectors_aligned(monkeypatch):
    """The vectors of a DP5 work enlarged mid-run start on ALIGN-byte boundaries, as a new work's do (the
    stage and norm passes then split no vector load across two cache lines); the run's numbers are those
    of a run that never enlarges its buffer."""
    from chainode.solvers import _dopri

    scene = cn.Scene(cn.Chain.uniform(400, right_wall="rigid"), impact_velocity=0.2, t_end=_solitary_time(560),
                     n_out=21)
    made = []
    enlarge = _active.enlarge_dp5

    def keep(*args):
        out = enlarge(*args)
        made.append(out[0])
        return out

    monkeypatch.setattr(_active, "BUFFER_MIN", 400)
    whole = _solve(scene, method="dp5", active=True, rtol=1e-8)
    assert not made
    monkeypatch.setattr(_active, "BUFFER_MIN", 1)
    monkeypatch.setattr(_active, "enlarge_dp5", keep)
    tr = _solve(scene, method="dp5", active=True, rtol=1e-8)
    assert tr.stats.success and len(made) > 1
    for w in made:
        for name in ("y", "k1", "k", "y_stage", "y_new", "rcont"):
            assert getattr(w, name).ctypes.data % _dopri.ALIGN == 0, name
    np.testing.assert_array_equal(tr.displacement, whole.displacement)
    assert tr.stats.nsteps == whole.stats.nsteps
