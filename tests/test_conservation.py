"""Conservation laws, reversibility, precompression at rest, self-similarity."""

import numpy as np
import pytest
from conftest import T2, rel_max_error

import chainode as cn


def test_container_energy_drift_at_tight_tolerance(container_scene):
    traj = cn.solve(container_scene, method="RK45", rtol=1e-10)
    assert traj.stats.success
    # the drift is itself a chaotic quantity on this scene: over 1-ulp changes of v0 it spreads over
    # 0.76 .. 1.27e-7 at rtol 1e-10 (so a bound of 1e-7 passes or fails by the machine's rounding)
    assert traj.energy_error <= 3e-7
    # the energy is the impact's kinetic energy
    m1 = container_scene.chain.mass[0]
    assert traj.energy[0] == pytest.approx(0.5 * m1 * 0.2**2, rel=1e-14)


def test_energy_drift_shrinks_with_tolerance(container_scene):
    errs = [cn.solve(container_scene, method="RK45", rtol=r).energy_error for r in (1e-6, 1e-8, 1e-10)]
    assert errs[0] > errs[1] > errs[2]


def test_free_chain_momentum_is_conserved(container_scene):
    traj = cn.solve(container_scene, method="DOP853", rtol=1e-8)
    p = traj.velocity @ container_scene.chain.mass
    np.testing.assert_allclose(p, p[0], rtol=1e-12)


def test_time_reversibility():
    chain = cn.Chain.from_beads([3e-3] * 5 + [2e-3] * 10 + [3e-3] * 5, cn.STEEL)
    T = 3e-4
    fwd = cn.Scene(chain, impact_velocity=0.3, t_end=T, n_out=2)
    a = cn.solve(fwd, method="DOP853", rtol=1e-13)
    y_end = np.empty(2 * chain.n_beads)
    y_end[0::2], y_end[1::2] = a.displacement[-1], -a.velocity[-1]
    assert np.count_nonzero(np.abs(a.velocity[-1]) > 1e-3) > 5   # the wave is under way

    # integrate the flipped state back over T with the same kernel
    from scipy.integrate import solve_ivp

    from chainode import kernel

    P = chain.kernel_params()
    f, _ = kernel.scipy_functions(P, kernel.Counter())
    back = solve_ivp(f, (0, T), y_end, method="DOP853", rtol=1e-13, atol=1e-22)
    x0, v0 = back.y[0::2, -1], -back.y[1::2, -1]
    assert np.max(np.abs(x0)) <= 1e-8 * np.max(np.abs(a.displacement))
    v_init = np.zeros(chain.n_beads)
    v_init[0] = 0.3
    assert np.max(np.abs(v0 - v_init)) <= 1e-8 * 0.3


def test_precompressed_chain_with_wall_is_static_and_stays_at_rest():
    F0 = 2.0
    chain = cn.Chain.container(n_left=5, n_middle=20, n_right=5, right_wall="same", static_force=F0)
    assert chain.static_residual() < 1e-12 * F0
    assert chain.external_force == (F0, 0.0)
    np.testing.assert_allclose(chain.k * chain.delta0**1.5, F0, rtol=1e-14)
    scene = cn.Scene(chain, impact_velocity=0.0, t_end=0.05, n_out=11)
    traj = cn.solve(scene, method="DOP853", rtol=1e-10)
    assert np.max(np.abs(traj.displacement)) < 1e-9 * chain.delta0.min()
    assert np.max(np.abs(traj.velocity)) < 1e-9


def test_precompression_with_two_walls_and_no_walls_is_in_equilibrium():
    for lw, rw in (("rigid", "same"), (None, None)):
        chain = cn.Chain.uniform(10, left_wall=lw, right_wall=rw, static_force=0.5)
        assert chain.check_static_equilibrium() < 1e-12


def _scaled_pair(chain, lam, rtol, method="RK45"):
    """Runs at v0 and lam*v0 sampled at times that map onto one another."""
    v0, a, b = 0.2, lam ** 0.8, lam ** 0.2
    t = np.linspace(0, T2, 101)
    base = cn.Scene(chain, impact_velocity=v0, t_end=T2, t_out=t, quantities=("displacement",))
    fast = cn.Scene(chain, impact_velocity=lam * v0, t_end=T2 / b, t_out=t / b,
                    quantities=("displacement",))
    return (cn.solve(base, method=method, rtol=rtol).displacement,
            cn.solve(fast, method=method, rtol=rtol).displacement / a)


def test_container_is_self_similar_without_precompression():
    # RK45's achieved error falls steadily with rtol here; DOP853's does not (see docs)
    x1, x8 = _scaled_pair(cn.Chain.container(), 8.0, 1e-13)
    assert rel_max_error(x8, x1) <= 1e-7


def test_precompression_breaks_self_similarity():
    chain = cn.Chain.container(right_wall="same")
    F0 = chain.static_force_for_overlap(1e-7, contact=1)   # l0 = 1e-4 mm on a large-large contact
    x1, x8 = _scaled_pair(chain.with_static_force(F0), 8.0, 1e-9)
    assert rel_max_error(x8, x1) > 1e-3
