"""The compiled DOPRI5 loop against a plain numpy DOPRI5 written here, operation for operation.

The reference below is Hairer's DOPRI5 as the module docstring of
``chainode.solvers._dopri`` states it (tableau, RMS error norm, PI controller, starting
step, continuous extension), in numpy on whole vectors, with its own copy of the
coefficients. Every floating-point operation is the compiled loop's, in the same order
(the starting step's sums are serial left-to-right sums, ``np.add.accumulate``; the error
norm's sum is taken in the loop's 8 lanes, each a serial sum, combined pairwise), so the
two must take the same steps and give the same numbers, not merely close ones: any change
of the loop that alters a step by rounding shows up here.
"""

import math

import numpy as np
import pytest

import chainode as cn
from chainode import kernel
from chainode._jit import subnormals_flushed
from chainode.solvers import compiled, resolve_atol

T2 = cn.PROGRAM_UNITS.to_si(2.0, "time")

# Dormand & Prince (1980), with Shampine's continuous extension, as in Hairer's dopri5.f
A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
]
B = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
E = [71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40]
DC = [-12715105075 / 11282082432, 0.0, 87487479700 / 32700410799, -10690763975 / 1880347072,
      701980252875 / 199316789632, -1453857185 / 822651844, 69997945 / 29380423]
SAFE, BETA, FACMIN, FACMAX = 0.9, 0.04, 0.2, 10.0
ALPHA = 0.2 - 0.75 * BETA


def _combination(coef, ks):
    """``c_0 k_0 + c_1 k_1 + ...`` summed left to right, skipping zero coefficients."""
    acc = None
    for c, k in zip(coef, ks):
        if c == 0.0:
            continue
        acc = c * k if acc is None else acc + c * k
    return acc


def _serial_sum(v):
    return float(np.add.accumulate(v)[-1])


LANES = 8


def _lane_sum(v):
    """The error norm's sum: lane ``l`` adds ``v[l], v[l + 8], ...`` in order from 0.0 (a lane past
    the end of ``v`` stays 0.0), then ``((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))``."""
    padded = np.zeros(-(-v.size // LANES) * LANES)
    padded[:v.size] = v
    lanes = np.add.accumulate(padded.reshape(-1, LANES), axis=0)[-1] if v.size else np.zeros(LANES)
    return float(((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7])))


def test_lane_sum_is_not_the_serial_sum():
    """The lane order matters: on these numbers it differs from a serial sum and from the same lanes
    combined serially, so the reference below checks the loop's order, not just some sum."""
    v = np.array([1.0] + [1e-16] * 10)
    lanes = np.add.accumulate(np.concatenate([v, np.zeros(5)]).reshape(-1, LANES), axis=0)[-1]
    assert len({_lane_sum(v), _serial_sum(v), _serial_sum(lanes)}) == 3


@pytest.mark.parametrize("s0, s1", [(0, 0), (0, 5), (0, 8), (0, 11), (3, 3), (3, 19), (5, 285)])
def test_the_loops_lane_sum_is_the_references(s0, s1):
    from chainode.solvers import _dopri

    q = np.random.default_rng(s1).lognormal(0.0, 6.0, size=300)
    assert _dopri._lane_sum(q, s0, s1) == _lane_sum(q[s0:s1])


def numpy_attempt(y, k1, h, f, atol, rtol):
    """One DOPRI5 attempt of size ``h`` from ``y`` (derivative ``k1``; ``f`` the RHS): ``(stages k1 .. k7, stage
    states 2 .. 6, 5th-order solution, error terms (e_i / sk_i)², error norm)``."""
    ks, states = [k1], []
    for row in A[1:]:
        states.append(y + (h * row[0] * k1 if len(row) == 1 else h * _combination(row, ks)))
        ks.append(f(states[-1]))
    yn = y + h * _combination(B, ks)
    ks.append(f(yn))
    e = h * _combination(E, ks)
    sk = atol * 1.0 + rtol * np.maximum(np.abs(y), np.abs(yn))
    terms = (e / sk) ** 2
    return ks, states, yn, terms, math.sqrt(_lane_sum(terms) / y.size)


def numpy_dopri5(scene, rtol):
    """``(times, states, nsteps, nreject, nrhs)`` of DOPRI5 on ``scene`` at ``rtol`` (default atol)."""
    P = scene.kernel_params()
    atol = resolve_atol(scene, rtol, None)
    y = kernel.work_state(scene.initial_state(), P)
    nrhs = 0

    def f(state):
        nonlocal nrhs
        out = np.empty_like(state)
        kernel.rhs(state, out, P)
        nrhs += 1
        return out

    t, t_end = scene.t_start, scene.t_end
    h_max = t_end - t
    # Hairer's starting step, from the beads' states (the dissipated work left out)
    b = 2 * P.inv_mass.shape[0]
    k1 = f(y)
    sk = atol[:b] + rtol * np.abs(y[:b])
    dnf = _serial_sum((k1[:b] / sk) ** 2)
    dny = _serial_sum((y[:b] / sk) ** 2)
    h = 1e-6 * h_max if (dnf <= 1e-10 or dny <= 1e-10) else math.sqrt(dny / dnf) * 0.01
    h = min(h, h_max)
    y1 = y.copy()
    y1[:b] += h * k1[:b]
    f1 = f(y1)
    der2 = math.sqrt(_serial_sum(((f1[:b] - k1[:b]) / sk) ** 2)) / h
    der12 = max(der2, math.sqrt(dnf))
    h1 = max(1e-6 * h_max, h * 1e-3) if der12 <= 1e-15 else (0.01 / der12) ** 0.2
    h = min(100.0 * h, h1, h_max)

    times = scene.times
    rows = [y.copy()] if times[0] == t else []
    j = len(rows)
    err_old, rejected = 1e-4, False
    nsteps = nreject = 0
    while t < t_end:
        h = min(h, h_max)
        last = t + 1.01 * h >= t_end
        if last:
            h = t_end - t
        ks, _, yn, _, err = numpy_attempt(y, k1, h, f, atol, rtol)
        k7 = ks[-1]
        assert math.isfinite(err)
        fac_err = err ** ALPHA
        if err > 1.0:
            h = h / min(1.0 / FACMIN, fac_err / SAFE)
            nreject += 1
            rejected = True
            continue
        fac = max(1.0 / FACMAX, min(1.0 / FACMIN, (fac_err / err_old ** BETA) / SAFE))
        h_new = h / fac
        err_old = max(err, 1e-4)
        nsteps += 1
        if rejected:
            h_new = min(h_new, h)
        rejected = False
        t_new = t_end if last else t + h
        if j < times.size and times[j] < t_new:
            dy = yn - y
            bspl = h * k1 - dy
            r = (y, dy, bspl, dy - h * k7 - bspl, h * _combination(DC, ks))
        while j < times.size and times[j] <= t_new:
            if times[j] == t_new:
                rows.append(yn.copy())
            else:
                theta = (times[j] - t) / h
                theta1 = 1.0 - theta
                rows.append(r[0] + theta * (r[1] + theta1 * (r[2] + theta * (r[3] + theta1 * r[4]))))
            j += 1
        t, y, k1 = t_new, yn, k7
        h = min(h_new, h_max)
    return np.array(rows), nsteps, nreject, nrhs


def _damped_walled_scene():
    """General layout: walls, precompression, background damping (the dissipated work is a state)."""
    chain = cn.Chain.container(6, 12, 6, right_wall="same", static_force=2.0, background_damping=0.05)
    return cn.Scene(chain, impact_velocity=0.1, t_end=0.5 * T2, n_out=41)


@pytest.mark.parametrize("case", ["container", "damped walled chain", "many outputs a step", "small buffer"])
def test_dp5_takes_the_steps_of_a_plain_numpy_dopri5(container_scene, case, monkeypatch):
    """Every step and every output of the compiled loop, to the bit: an output inside a step from its stages, several
    inside one step from its dense-output coefficients, and those of a step whose outputs did not all fit in
    the output buffer from the coefficients kept for the next call."""
    scene, rtol = (container_scene, 1e-7) if case != "damped walled chain" else (_damped_walled_scene(), 1e-8)
    if case == "many outputs a step":
        scene = scene.with_(n_out=3001)
    if case == "small buffer":
        scene = scene.with_(n_out=3001)
        monkeypatch.setattr(compiled, "_BUFFER_FLOATS", 7 * 2 * scene.chain.n_beads)   # rows of 6 outputs
    with subnormals_flushed():            # as the compiled loop runs (numpy in this thread too)
        ref, nsteps, nreject, nrhs = numpy_dopri5(scene, rtol)
    traj = cn.solve(scene, "dp5", rtol=rtol, active=False)
    s = traj.stats
    if case != "damped walled chain":     # outputs per step: mostly one; several; several, across buffer fills
        assert (scene.times.size < s.nsteps) == (case == "container")
    assert (s.nsteps, s.nreject, s.nrhs) == (nsteps, nreject, nrhs)
    assert nreject > 0                    # the rejection branch of the controller is exercised
    M = scene.chain.n_beads
    np.testing.assert_array_equal(traj.displacement, ref[:, 0:2 * M:2])
    np.testing.assert_array_equal(traj.velocity, ref[:, 1:2 * M:2])


def test_the_windows_work_state_gets_its_error_terms():
    """On a window the stage passes do not reach the dissipated work (the state after the beads'):
    its 5th-order update writes the error vector's first terms too, which the error norm reads."""
    from chainode.solvers import _active, _dopri

    n = 6
    rng = np.random.default_rng(1)
    w = _dopri.new_work(rng.normal(size=n + 1), 0.0, 1.0, 0.0, 1.0)
    w.k1[:] = rng.normal(size=n + 1)
    w.k[:] = rng.normal(size=w.k.shape)
    w.y_stage[:] = np.nan
    _active._work_attempt(w, 0.1, n)
    want = _combination(E[:6], [w.k1[n], 0.0, w.k[1, n], w.k[2, n], w.k[3, n], w.k[4, n]])
    assert w.y_stage[n] == want
    assert np.isnan(w.y_stage[:n]).all()


def test_the_work_vectors_are_aligned_copies():
    """The loop's vectors start on 64-byte boundaries (whole vector loads, no cache-line splits), are
    C-contiguous zeros of the right shapes, and the state is a copy of ``y0``."""
    from chainode.solvers import _dopri

    for n in (1, 7, 280, 281):
        y0 = np.arange(n, dtype=float)
        w = _dopri.new_work(y0, 0.0, 1.0, 0.0, 1.0)
        for name in ("y", "k1", "k", "y_stage", "y_new", "rcont"):
            a = getattr(w, name)
            assert a.ctypes.data % _dopri.ALIGN == 0, name
            assert a.flags.c_contiguous and a.dtype == np.float64
        assert w.k.shape == (6, n) and w.rcont.shape == (5, n)
        assert not np.any(w.k1) and not np.any(w.k) and not np.any(w.y_stage)
        np.testing.assert_array_equal(w.y, y0)
        y0[:] = -1.0
        assert w.y[0] == 0.0                 # a copy, not a view of y0
        names = ("y", "k1", "k", "y_stage", "y_new", "rcont")
        for q, name in enumerate(names):     # views of one block: none overlaps another
            getattr(w, name)[...] = q
        for q, name in enumerate(names):
            assert np.all(getattr(w, name) == q), name
    assert _dopri.aligned_zeros((3, 8))[1].ctypes.data % _dopri.ALIGN == 0   # rows of 64 bytes: aligned too


@pytest.fixture
def one_attempt(container_scene):
    """A work at the container's initial state and what one attempt of DOPRI5 from it makes (the numpy
    reference above, whose attempts the loop's match bit for bit): ``(w, h, rtol, atol, P, err, k, y_new,
    y_stage, edge, s, n)``, the work's stages ``k`` and ``w.k1`` filled with the attempt's."""
    from chainode.solvers import _dopri

    rtol = 1e-7
    P = container_scene.kernel_params()
    y0 = container_scene.initial_state()
    atol = resolve_atol(container_scene, rtol, None)
    w = _dopri.new_work(y0, container_scene.t_start, container_scene.t_end, 0.0, container_scene.t_end)

    def f(state):
        out = np.empty_like(state)
        kernel.rhs(state, out, P)
        return out

    with subnormals_flushed():
        h = _dopri.initial_step(w, rtol, atol, P)
        ks, states, yn, terms, err = numpy_attempt(w.y.copy(), w.k1.copy(), h, f, atol, rtol)
    assert 0.0 < err
    w.k[:] = ks[1:]
    b = 2 * P.inv_mass.shape[0] - 2                       # the last bead's displacement
    edge = np.array([[v[0], v[b]] for v in (w.y, *states, yn)])
    return w, h, rtol, atol, P, err, w.k.copy(), yn, terms, edge, w.s.copy(), w.n.copy()


@pytest.mark.parametrize("name", ["attempt_arithmetic", "attempts_in_place"])
def test_the_benchmarks_attempts_are_the_loops(one_attempt, container_scene, name):
    """The benchmarks' pieces of an attempt compute what an attempt of the loop computes, to the bit, whatever the
    number of attempts (the state does not move): ``attempt_arithmetic`` (the vector passes, norm and controller
    without RHS calls, reading the stages as they are) and ``attempts_in_place`` (whole attempts without the
    loop's bookkeeping, its stages made again). The same 5th-order solution, error terms, stage states (read at
    the chain's ends, as the loop records them) and error norm, and the work's step state left alone."""
    from chainode.solvers import _dopri

    w, h, rtol, atol, P, err, k, yn, terms, edge, s, n = one_attempt
    wiped = ("y_new", "y_stage", "edge") + (("k",) if name == "attempts_in_place" else ())
    for field in wiped:
        getattr(w, field)[...] = np.nan
    with subnormals_flushed():
        got = getattr(_dopri, name)(w, h, rtol, atol, P, 3)
    assert got == err
    np.testing.assert_array_equal(w.k, k)               # read as they are, or made again
    np.testing.assert_array_equal(w.y_new, yn)
    np.testing.assert_array_equal(w.y_stage, terms)
    np.testing.assert_array_equal(w.edge, edge)         # every stage state, at the chain's two ends
    np.testing.assert_array_equal(w.y, container_scene.initial_state())
    np.testing.assert_array_equal(w.s, s)
    np.testing.assert_array_equal(w.n, n)
    if name == "attempt_arithmetic":                    # no RHS call: the stages are not made again
        w.k[...] = np.nan
        with subnormals_flushed():
            _dopri.attempt_arithmetic(w, h, rtol, atol, P, 1)
        assert np.isnan(w.y_new).all()
