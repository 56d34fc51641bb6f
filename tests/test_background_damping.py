"""Background damping of each bead against the fixed frame (a force −η v), through every method."""

import math
import warnings

import numpy as np
import pytest
from methods import METHODS, check_dissipative_run

import chainode as cn
from chainode import kernel

RADIUS = 4e-3


def _solve(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cn.SuspectResultWarning)
        return cn.solve(*args, **kw)


# ------------------------------------------------------------------ one free bead: exact
@pytest.mark.parametrize("case", METHODS, ids=[c.name for c in METHODS])
def test_one_bead_follows_the_exact_damped_free_motion(case):
    """v(t) = v0 e^(−η t/m), x(t) = v0 τ (1 − e^(−t/τ)), W(t) = ½ m v0² (1 − e^(−2t/τ)), τ = m/η."""
    eta, v0 = 0.02, 0.3
    chain = cn.Chain.uniform(1, radius=RADIUS, background_damping=eta)
    m = chain.mass[0]
    tau = m / eta
    scene = cn.Scene(chain, impact_velocity=v0, t_end=2 * tau, n_out=21)
    kw = {"rtol": case.rtol} if case.rtol is not None else {"dt": tau / 2000}
    traj = cn.solve(scene, method=case.name, **kw)
    t = traj.time
    bound = 1e-6  # every method; Verlet (second order) errs by about (dt/τ)² ~ 3e-7
    np.testing.assert_allclose(traj.velocity[:, 0], v0 * np.exp(-t / tau), rtol=0, atol=bound * v0)
    np.testing.assert_allclose(traj.displacement[:, 0], v0 * tau * -np.expm1(-t / tau), rtol=0, atol=bound * v0 * tau)
    w_exact = 0.5 * m * v0**2 * -np.expm1(-2 * t / tau)
    np.testing.assert_allclose(traj.dissipated, w_exact, rtol=0, atol=bound * 0.5 * m * v0**2)
    assert w_exact[-1] > 0.9 * traj.energy[0]  # the bead has lost most of its energy
    assert traj.energy_error < 1e-6 and not traj.stats.suspect


def test_the_jacobian_gains_minus_eta_over_m_on_the_velocity_diagonal():
    eta = np.array([0.0, 0.01, 0.03, 0.5, 2.0])
    damped = cn.Chain.from_beads([4e-3, 3e-3, 2e-3, 2e-3, 4e-3], left_wall="rigid", background_damping=eta)
    plain = cn.Chain.from_beads([4e-3, 3e-3, 2e-3, 2e-3, 4e-3], left_wall="rigid")
    rng = np.random.default_rng(2)
    y = np.zeros(10)
    y[0::2] = rng.normal(scale=3e-7, size=5)
    y[1::2] = rng.normal(scale=0.1, size=5)
    Pd, P0 = damped.kernel_params(), plain.kernel_params()
    assert kernel.bands(Pd) == (kernel.LBAND, kernel.UBAND)  # the band stays that of the elastic law
    a, b = np.zeros((5, 10)), np.zeros((5, 10))
    kernel.jacobian_banded(y, a, Pd)
    kernel.jacobian_banded(y, b, P0)
    diff = kernel.banded_to_dense(a) - kernel.banded_to_dense(b)
    expected = np.zeros((10, 10))
    expected[np.arange(1, 10, 2), np.arange(1, 10, 2)] = -eta / damped.mass
    np.testing.assert_allclose(diff, expected, rtol=1e-14, atol=0)
    # the right-hand side and the dissipated power
    fd, f0 = np.empty(11), np.empty(11)
    yw = np.append(y, 0.0)
    kernel.rhs(yw, fd, Pd)
    kernel.rhs(yw, f0, P0)
    np.testing.assert_allclose(fd[1:10:2] - f0[1:10:2], -eta * y[1::2] / damped.mass, rtol=1e-9, atol=1e-9)
    assert fd[10] == pytest.approx(np.sum(eta * y[1::2] ** 2), rel=1e-14)


# ------------------------------------------------------------------ a chain, every method
@pytest.fixture(scope="module")
def damped_reference():
    eta = np.linspace(0.0, 0.4, 12)  # per bead, kg/s
    chain = cn.Chain.uniform(12, radius=RADIUS, right_wall="same", background_damping=eta)
    scene = cn.Scene(chain, impact_velocity=0.4, t_end=1.5e-4, n_out=61)
    return scene, cn.solve(scene, method="DOP853", rtol=1e-12)


@pytest.mark.parametrize("case", METHODS, ids=[c.name for c in METHODS])
def test_energy_balance_with_background_damping_on_every_method(case, damped_reference):
    scene, ref = damped_reference
    check_dissipative_run(case, scene, ref, min_loss=0.01, loss_tol=1e-6)


# ------------------------------------------------------------------ similarity
def test_background_damping_breaks_the_collapse_and_its_exponent_restores_it():
    chain = cn.Chain.container(n_left=5, n_middle=10, n_right=5, background_damping=0.05)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=2e-4, n_out=101)
    fixed = cn.collapse_residual(cn.lambda_sweep(scene, (1, 8), method="dp5", rtol=1e-11)).max
    scaled = cn.collapse_residual(cn.lambda_sweep(scene, (1, 8), method="dp5", rtol=1e-11, scale_damping=True)).max
    assert fixed > 1e-4 and scaled < 1e-8
    fast = cn.scaled_scene(scene, 32.0, scale_damping=True)
    np.testing.assert_allclose(fast.chain.background_damping, 0.05 * 2.0, rtol=1e-12)  # λ^((p−1)/(p+1)) = 2
    assert cn.scaling_exponents(1.5).damping(0.0) == pytest.approx(0.2, abs=1e-15)


# ------------------------------------------------------------------ the active window
def _long_scene(law, eta, n_beads=500, n_wave=100):
    chain = cn.Chain.uniform(n_beads, law=law, background_damping=eta)
    c = math.sqrt(chain.k[0] * (2 * RADIUS) ** 2.5 / chain.mass[0])
    v_s = (16 / 25) ** 0.2 * c**0.8 * 0.13**0.2
    return cn.Scene(chain, impact_velocity=0.2, t_end=n_wave * 2 * RADIUS / v_s, n_out=11)


@pytest.mark.parametrize(
    "law, eta",
    [(None, 0.05), (cn.ViscoelasticHertz(damping_time=2e-8), 0.02)],
    ids=["background", "viscoelastic+background"],
)
def test_active_window_integrates_the_dissipated_work(law, eta):
    scene = _long_scene(law, eta)
    full = _solve(scene, method="dp5", rtol=1e-9, active=False)
    act = _solve(scene, method="dp5", rtol=1e-9, active=True)
    ex = act.stats.extra
    assert ex["active"] and ex["n_freeze"] > 5 and ex["active_max"] < 0.5 * scene.chain.n_beads
    scale = np.max(np.abs(full.displacement))
    assert np.max(np.abs(act.displacement - full.displacement)) < 1e-5 * scale  # both at rtol 1e-9
    assert np.max(np.abs(act.velocity - full.velocity)) < 1e-5 * 0.2
    # frozen beads: the exact damped motion, their loss in the work
    frozen = slice(0, ex["active_final"][0])
    assert np.max(np.abs(act.velocity[-1, frozen] - full.velocity[-1, frozen])) < 1e-6 * 0.2
    assert act.dissipated[-1] > 1e-3 * act.energy[0]
    assert act.dissipated[-1] == pytest.approx(full.dissipated[-1], rel=1e-6)
    assert act.energy_error < 1e-6 and full.energy_error < 1e-6
    v_full = _solve(scene, method="verlet", active=False)
    v_act = _solve(scene, method="verlet", active=True)
    assert v_act.stats.nsteps == v_full.stats.nsteps and v_act.stats.extra["n_freeze"] > 5
    assert np.max(np.abs(v_act.displacement - v_full.displacement)) < 1e-6 * scale
    assert v_act.dissipated[-1] == pytest.approx(v_full.dissipated[-1], rel=1e-5)


def test_active_window_without_damping_is_unchanged_by_the_work_slot():
    """An elastic chain has no work state: the window runs as before (no dissipated record)."""
    scene = _long_scene(None, 0.0)
    act = _solve(scene, method="dp5", rtol=1e-9, active=True)
    assert act.dissipated is None and act.stats.extra["active"]


# ------------------------------------------------------------------ inputs
def test_bad_background_damping_names_the_argument():
    with pytest.raises(cn.InputError, match="^background_damping: must be >= 0 kg s-1"):
        cn.Chain.uniform(3, background_damping=-0.1)
    with pytest.raises(cn.InputError, match="^background_damping: .*bead 2 has -1"):
        cn.Chain.uniform(3, background_damping=[0.0, -1.0, 0.0])
    with pytest.raises(cn.InputError, match="^background_damping: expected one value for all beads or 3"):
        cn.Chain.uniform(3, background_damping=[0.1, 0.1])
    with pytest.raises(cn.InputError, match="^background_damping: must be finite"):
        cn.Chain.uniform(3, background_damping=float("nan"))
    with pytest.raises(cn.InputError, match="^background_damping: expected a number"):
        cn.Chain.uniform(3, background_damping="lots")


def test_background_damping_round_trips_and_the_striker_takes_bead_one_s():
    chain = cn.Chain.uniform(3, background_damping=[0.1, 0.2, 0.3])
    assert cn.Chain.from_dict(chain.to_dict()).background_damping.tolist() == [0.1, 0.2, 0.3]
    scene = cn.Scene(chain, striker=cn.Striker(radius=RADIUS, velocity=0.1), t_end=1e-4)
    assert scene.model_chain.background_damping.tolist() == [0.1, 0.1, 0.2, 0.3]
    assert "background_damping" in repr(chain)
    assert not cn.Chain.uniform(3).kernel_params().dissipative
