"""Every compiled specialisation of the kernel against the general path, on every scene family."""

from __future__ import annotations

import numpy as np
import pytest

import chainode as cn
from chainode import contacts, kernel
from chainode.dissipation import RateCompiled
from chainode.solvers import compiled

V0 = 0.2
T_SHORT = 4e-5


def _scene(chain, **kw):
    kw.setdefault("impact_velocity", V0)
    return cn.Scene(chain, t_end=T_SHORT, n_out=5, **kw)


FAMILIES = {
    "container": _scene(cn.Chain.container(6, 10, 6)),
    "uniform p": _scene(cn.Chain.uniform(12, radius=2e-3, p=2.5, k=1e14)),
    "walls": _scene(cn.Chain.uniform(24, left_wall="same", right_wall="rigid")),
    "preload": _scene(cn.Chain.container(4, 8, 4, static_force=2.0)),
    "striker": _scene(cn.Chain.uniform(12), impact_velocity=0.0, striker=cn.Striker(radius=4e-3, velocity=0.3)),
    "mixed p": _scene(
        cn.Chain.from_beads(
            [2e-3] * 12, p=[1.5] * 6 + [2.5] * 5, k=[5e9] * 6 + [1e14] * 5, right_wall=cn.Wall(1e14, 2.5)
        )
    ),
    "mixed laws": _scene(cn.Chain.uniform(12, right_wall=cn.Wall(1e14, 2.5))),  # Hertz contacts, p = 2.5 wall
    "gaps": _scene(cn.Chain.uniform(12, radius=2e-3, gap=[0.0] * 6 + [3e-8] * 5)),
    "dissipative": _scene(
        cn.Chain.uniform(
            12,
            radius=2e-3,
            law=[cn.ViscoelasticHertz(damping_time=2e-7)] * 3
            + [cn.PowerLaw()] * 2
            + [cn.Dashpot(c=0.5)] * 3
            + [cn.HuntCrossley(chi=0.3)] * 3,
        )
    ),
    "damped": _scene(cn.Chain.uniform(24, radius=2e-3, background_damping=2e-3)),
    "dissipative walls": _scene(cn.Chain.uniform(12, radius=2e-3, right_wall="rigid", law=cn.HuntCrossley(chi=0.3))),
}
# what each family compiles to: (compiled laws, layout)
EXPECTED = {
    "container": ([contacts.HertzCompiled], kernel.PlainLayout),
    "uniform p": ([contacts.PowerCompiled], kernel.PlainLayout),
    "walls": ([contacts.HertzCompiled], kernel.GeneralLayout),
    "preload": ([contacts.HertzCompiled], kernel.GeneralLayout),
    "striker": ([contacts.HertzCompiled], kernel.PlainLayout),
    "mixed p": ([contacts.PowerCompiled], kernel.GeneralLayout),
    "mixed laws": ([contacts.HertzCompiled, contacts.PowerCompiled], kernel.GeneralLayout),
    "gaps": ([contacts.HertzCompiled], kernel.GeneralLayout),
    "dissipative": ([RateCompiled, contacts.HertzCompiled], kernel.PlainLayout),
    "damped": ([contacts.HertzCompiled], kernel.GeneralLayout),
    "dissipative walls": ([RateCompiled], kernel.GeneralLayout),
}


def _states(scene, n=3):
    """Random states that open and close contacts (and a dissipated work where it is a state)."""
    rng = np.random.default_rng(7)
    P = scene.kernel_params()
    M = P.inv_mass.shape[0]
    out = []
    for _ in range(n):
        y = np.zeros(kernel.state_size(P))
        y[0 : 2 * M : 2] = rng.normal(0, 1e-6, M)
        y[1 : 2 * M : 2] = rng.normal(0, 0.2, M)
        out.append(y)
    return out


def _assert_ulps(a, b, ulps=4):
    scale = np.maximum(np.abs(b), np.finfo(float).tiny)
    assert np.all(np.abs(a - b) <= ulps * np.spacing(scale)), np.max(np.abs(a - b) / np.spacing(scale))


def _generalised(monkeypatch):
    """Make every scene hand the solvers the general variant of its kernel parameters."""
    specialised = cn.Scene.kernel_params
    monkeypatch.setattr(cn.Scene, "kernel_params", lambda self: kernel.generalise(specialised(self)))


def test_the_families_compile_to_their_variants():
    for family, scene in FAMILIES.items():
        P = scene.kernel_params()
        laws, lay = EXPECTED[family]
        assert sorted(type(kd).law.__name__ for kd in P.kinds) == sorted(c.__name__ for c in laws), family
        assert type(P.spec) is lay, family
        G = kernel.generalise(P)
        assert type(G.spec) is kernel.GeneralLayout
        assert contacts.HertzCompiled not in [type(kd).law for kd in G.kinds]
        # the same law on every contact as before, through the remapped codes
        assert [type(P.kinds[c]).law.general or type(P.kinds[c]).law for c in P.law] == [
            type(G.kinds[c]).law for c in G.law
        ]


@pytest.mark.parametrize("family", list(FAMILIES))
def test_specialised_kernel_equals_the_general_one(family):
    scene = FAMILIES[family]
    P = scene.kernel_params()
    G = kernel.generalise(P)
    n = kernel.state_size(P)
    M = P.inv_mass.shape[0]
    lb, ub = kernel.bands(P)
    for y in _states(scene):
        a, b = np.empty(n), np.empty(n)
        kernel.rhs(y, a, P)
        kernel.rhs(y, b, G)
        _assert_ulps(a, b)
        assert np.any(a[1 : 2 * M : 2] != 0.0)  # the states load some contacts
        ja, jb = np.zeros((lb + ub + 1, n)), np.zeros((lb + ub + 1, n))
        kernel.jacobian_banded(y, ja, P)
        kernel.jacobian_banded(y, jb, G)
        _assert_ulps(ja, jb)
        assert kernel.energy(y, P) == pytest.approx(kernel.energy(y, G), rel=1e-15, abs=0)
        assert kernel.dissipated_power(y, P) == pytest.approx(kernel.dissipated_power(y, G), rel=1e-15, abs=0)
        work = np.zeros(M)
        assert kernel.frequency_bound_sq(y, P, work) == pytest.approx(kernel.frequency_bound_sq(y, G, work), rel=1e-15)
        # a window of the chain: the same numbers as the whole chain's on the beads inside
        lo, hi = 2, M - 3
        c = np.full(n, np.nan)
        kernel.rhs_window(y, c, P, lo, hi, lo - 1, hi)
        _assert_ulps(c[2 * lo : 2 * hi], a[2 * lo : 2 * hi])
        assert np.all(np.isnan(c[: 2 * lo])) and np.all(np.isnan(c[2 * hi : 2 * M]))
        if n > 2 * M:  # the work's rate: the power of the window's own contacts and beads
            assert c[2 * M] == pytest.approx(kernel.window_power(y, P, lo, hi, lo - 1, hi), rel=1e-15, abs=0)


def test_the_plain_layout_leaves_out_walls_and_loads_only_where_they_are_zero():
    P = FAMILIES["walls"].kernel_params()
    assert type(P.spec) is kernel.GeneralLayout
    plain = P._replace(spec=kernel.PlainLayout(0))  # forced wrong: the walls are dropped
    y = np.zeros(2 * P.inv_mass.shape[0])
    y[0] = -1e-7  # bead 1 pressed into the left wall
    a, b = np.empty_like(y), np.empty_like(y)
    kernel.rhs(y, a, P)
    kernel.rhs(y, b, plain)
    assert a[1] > 0.0 and b[1] == 0.0


@pytest.mark.parametrize("family", list(FAMILIES))
def test_specialised_dp5_runs_equal_the_general_path(family, monkeypatch):
    scene = FAMILIES[family]
    fast = cn.solve(scene, method="dp5", rtol=1e-8)
    _generalised(monkeypatch)
    slow = cn.solve(scene, method="dp5", rtol=1e-8)
    assert fast.stats.nsteps == slow.stats.nsteps and fast.stats.nrhs == slow.stats.nrhs
    scale = np.max(np.abs(slow.displacement))
    assert scale > 0
    assert np.max(np.abs(fast.displacement - slow.displacement)) <= 1e-12 * scale
    assert np.max(np.abs(fast.velocity - slow.velocity)) <= 1e-12 * np.max(np.abs(slow.velocity))


@pytest.mark.parametrize("family", ["container", "walls", "damped"])
def test_specialised_active_window_equals_the_general_path(family, monkeypatch):
    scene = FAMILIES[family]
    fast = cn.solve(scene, method="dp5", rtol=1e-8, active=True)
    assert fast.stats.extra["active"] and fast.stats.extra["active_max"] < scene.model_chain.n_beads
    _generalised(monkeypatch)
    slow = cn.solve(scene, method="dp5", rtol=1e-8, active=True)
    assert fast.stats.nsteps == slow.stats.nsteps and fast.stats.nrhs == slow.stats.nrhs
    assert fast.stats.extra["bead_rhs"] == slow.stats.extra["bead_rhs"]
    scale = np.max(np.abs(slow.displacement))
    assert np.max(np.abs(fast.displacement - slow.displacement)) <= 1e-12 * scale


@pytest.mark.parametrize(("family", "methods"), [("container", ("RK45", "cvode-adams")), ("dissipative", ("RK45",))])
def test_other_backends_run_the_specialised_kernel(family, methods, monkeypatch):
    scene = FAMILIES[family]
    fast = {m: cn.solve(scene, method=m, rtol=1e-8) for m in methods}
    _generalised(monkeypatch)
    for m, tr in fast.items():
        slow = cn.solve(scene, method=m, rtol=1e-8)
        assert tr.stats.nrhs == slow.stats.nrhs, m
        scale = np.max(np.abs(slow.displacement))
        assert np.max(np.abs(tr.displacement - slow.displacement)) <= 1e-12 * scale, m


def test_dp5_resumed_from_a_small_buffer_takes_the_same_steps(monkeypatch):
    """The loop swaps its state buffers (FSAL by swap) and stops when its output buffer is full:
    resumed output by output, it must take the very steps of one uninterrupted call."""
    scene = cn.Scene(cn.Chain.container(6, 10, 6), impact_velocity=V0, t_end=T_SHORT, n_out=23)
    whole = cn.solve(scene, method="dp5", rtol=1e-9)
    monkeypatch.setattr(compiled, "_BUFFER_FLOATS", 1)  # one output state per call of the loop
    pieces = cn.solve(scene, method="dp5", rtol=1e-9)
    assert pieces.stats.nsteps == whole.stats.nsteps and pieces.stats.nrhs == whole.stats.nrhs
    assert np.array_equal(pieces.displacement, whole.displacement)
    assert np.array_equal(pieces.velocity, whole.velocity)


def test_dense_output_between_steps_matches_a_tighter_run():
    """Output times inside steps come from the continuous extension, computed only on those steps:
    they agree with a much tighter run to the tolerance, at every output time."""
    scene = cn.Scene(cn.Chain.container(6, 10, 6), impact_velocity=V0, t_end=T_SHORT, n_out=41)
    loose = cn.solve(scene, method="dp5", rtol=1e-7)
    tight = cn.solve(scene, method="dp5", rtol=1e-12)
    assert loose.stats.nsteps < scene.times.size  # most outputs lie inside steps
    err = np.max(np.abs(loose.displacement - tight.displacement)) / np.max(np.abs(tight.displacement))
    assert 0 < err < 1e-4
