"""The shared kernel: Jacobian against finite differences, forces, energy, units."""

import numpy as np
import pytest

import chainode as cn
from chainode import kernel


def _loaded_chain():
    radii = [4e-3, 3e-3, 2e-3, 2e-3, 3.5e-3, 4e-3]
    return cn.Chain.from_beads(radii, cn.STEEL, left_wall="rigid", right_wall="same", static_force=0.7)


@pytest.mark.parametrize("chain", [
    _loaded_chain(),
    cn.Chain.from_beads([2e-3] * 5, cn.STEEL, p=[2.5, 2.0, 1.25, 3.0], k=[1e13, 3e11, 1e8, 1e16],
                        right_wall=1e10),
])
def test_banded_jacobian_matches_finite_differences(chain):
    P = chain.kernel_params()
    rng = np.random.default_rng(1)
    n = 2 * chain.n_beads
    y = np.zeros(n)
    y[0::2] = rng.normal(scale=3e-7, size=chain.n_beads)   # some contacts open, some closed
    y[1::2] = rng.normal(scale=0.1, size=chain.n_beads)
    ab = np.zeros((kernel.LBAND + kernel.UBAND + 1, n))
    kernel.jacobian_banded(y, ab, P)
    J = kernel.banded_to_dense(ab)
    f0 = np.empty(n)
    kernel.rhs(y, f0, P)
    Jfd = np.zeros((n, n))
    for j in range(n):
        h = 1e-13 if j % 2 == 0 else 1e-6
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        fp, fm = np.empty(n), np.empty(n)
        kernel.rhs(yp, fp, P)
        kernel.rhs(ym, fm, P)
        Jfd[:, j] = (fp - fm) / (2 * h)
    scale = np.abs(Jfd).max()
    assert np.max(np.abs(J - Jfd)) <= 1e-5 * scale
    # nothing outside the band
    i, j = np.nonzero(Jfd)
    assert np.all(i - j <= kernel.LBAND) and np.all(j - i <= kernel.UBAND)


def test_no_force_without_overlap_and_action_equals_reaction():
    chain = cn.Chain.uniform(4)
    P = chain.kernel_params()
    x = np.array([0.0, 1e-6, 1e-6, 3e-6])   # contact 1 open, contact 2 touching, 3 open
    assert np.all(kernel.forces(x, P) == 0.0)
    x = np.array([2e-6, 0.0, 0.0, 0.0])
    f = kernel.net_forces(x, P)
    assert f[0] == pytest.approx(-chain.k[0] * 2e-6**1.5) and f.sum() == pytest.approx(0, abs=1e-18)


def test_hertz_constants_of_the_reference_container():
    ch = cn.Chain.container()
    assert ch.k[0] == pytest.approx(6.651e9, rel=2e-4)       # large–large
    assert ch.k[19] == pytest.approx(5.430e9, rel=2e-4)      # large–small
    assert ch.k[25] == pytest.approx(4.703e9, rel=2e-4)      # small–small
    assert ch.mass[0] / ch.mass[25] == pytest.approx(8.0)
    same = cn.Chain.uniform(2, right_wall="same")
    rigid = cn.Chain.uniform(2, right_wall="rigid")
    assert same.right_wall.k == pytest.approx(np.sqrt(2) * same.k[0])
    assert rigid.right_wall.k == pytest.approx(2 * np.sqrt(2) * same.k[0])


def test_energy_is_zero_at_the_static_state_and_matches_its_definition():
    chain = _loaded_chain()
    P = chain.kernel_params()
    n = chain.n_beads
    assert kernel.energy(np.zeros(2 * n), P) == 0.0
    y = np.zeros(2 * n)
    y[0::2] = np.linspace(0, 1e-7, n)
    y[1::2] = 0.01
    d = kernel.overlaps(y[0::2], P)
    u = lambda k, p, d: k * np.maximum(d, 0) ** (p + 1) / (p + 1)  # noqa: E731
    e = 0.5 * (chain.mass * 0.01**2).sum() + (u(P.k, P.p, d) - u(P.k, P.p, P.delta0)).sum()
    lw, rw = chain.left_wall, chain.right_wall
    e += u(lw.k, lw.p, P.wall_delta0[0] - y[0]) - u(lw.k, lw.p, P.wall_delta0[0])
    e += u(rw.k, rw.p, P.wall_delta0[1] + y[-2]) - u(rw.k, rw.p, P.wall_delta0[1])
    assert kernel.energy(y, P) == pytest.approx(e, rel=1e-12)


def test_the_energy_is_its_terms_summed_in_order_to_the_bit():
    """kernel.energy computes its terms apart (a loop that vectorises, over the law table stored column by
    column) and sums them one after the other: the kinetic energies of the beads, then the contacts, then the
    ends, exactly as a term-by-term sum in that order gives."""
    rng = np.random.default_rng(3)
    chains = [cn.Chain.container(), _loaded_chain(),
              cn.Chain.from_beads([2e-3] * 5, cn.STEEL, p=[2.5, 2.0, 1.5, 3.0], k=[1e13, 3e11, 5e9, 1e16])]
    for chain in chains:
        P = chain.kernel_params()
        assert P.par.flags.f_contiguous and chain.kernel_params().par.flags.f_contiguous
        n = chain.n_beads
        for _ in range(5):
            y = np.zeros(kernel.state_size(P))
            y[0:2 * n:2] = 1e-7 * rng.standard_normal(n)
            y[1:2 * n:2] = 0.1 * rng.standard_normal(n)
            e = 0.0
            for i in range(n):
                e += kernel.kinetic_energy(P, i, y[2 * i + 1])
            for c in range(n - 1):
                e += kernel.contact_energy(P, c, y[2 * c], y[2 * c + 2])
            e = kernel.end_energy(e, P, y[0], y[2 * n - 2])
            assert kernel.energy(y, P) == e
            assert kernel.energy_series(np.stack([y, y]), P).tolist() == [e, e]


def test_program_units():
    pu = cn.PROGRAM_UNITS
    assert pu.from_si(0.2, "velocity") == pytest.approx(20.204, rel=1e-4)
    assert pu.scale("force") == pytest.approx(2.3126e-4, rel=1e-4)
    assert pu.to_si(pu.from_si(1.234, "energy"), "energy") == pytest.approx(1.234)


def test_vectorised_forces_match_the_compiled_contact_law():
    chain = cn.Chain.from_beads([2e-3] * 5, cn.STEEL, p=[2.5, 2.0, 1.5, 3.0], k=[1e13, 3e11, 5e9, 1e16])
    P = chain.kernel_params()
    x = np.array([3e-7, 1e-7, 2e-7, -1e-7, 0.0])
    d = kernel.overlaps(x, P)
    scalar = [kernel.contact_force(P, c, d[c], 0.0) for c in range(4)]
    np.testing.assert_allclose(kernel.forces(x, P), scalar, rtol=1e-14)
    np.testing.assert_array_equal(kernel.forces(x, P, np.array([1, 3])), kernel.forces(x, P)[[1, 3]])
    # a recorded force is the kernel's force of the recorded displacements
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=2e-6, n_out=5, quantities=("displacement", "force"))
    traj = cn.solve(scene, method="DOP853", rtol=1e-10, energy_bound=None)
    np.testing.assert_allclose(traj.force, kernel.forces(traj.displacement, P), rtol=1e-14, atol=0)


def test_forces_names_velocities_of_the_wrong_shape():
    import chainode as cn

    P = cn.Chain.uniform(4, radius=2e-3).kernel_params()
    with pytest.raises(cn.InputError, match=r"^v: expected velocities of the shape of x \(4,\), got \(3,\)"):
        kernel.forces(np.zeros(4), P, v=np.zeros(3))
