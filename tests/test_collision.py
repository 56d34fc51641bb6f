"""Two-body collisions against the closed forms (DESIGN: "Checks with known answers")."""

import numpy as np
import pytest

import chainode as cn

CASES = [
    # (radii, p, k) ; k None = Hertz for steel
    ((4e-3, 4e-3), 1.5, None),
    ((4e-3, 2e-3), 1.5, None),
    ((4e-3, 4e-3), 2.0, 3.0e11),
    ((3e-3, 2e-3), 2.0, 3.0e11),
    ((4e-3, 4e-3), 2.5, 1.0e14),
    ((2e-3, 4e-3), 2.5, 1.0e14),
]


def _contact_release(traj):
    """Time at which the overlap of contact 1 returns to zero, by linear interpolation.

    Near release δ'' ∝ δ^p vanishes, so linear interpolation of δ is very accurate.
    """
    d = traj.overlap[:, 0]
    peak = int(np.argmax(d))
    after = np.flatnonzero(d[peak:] <= 0)[0] + peak
    t0, t1 = traj.time[after - 1], traj.time[after]
    d0, d1 = d[after - 1], d[after]
    return t0 + (t1 - t0) * d0 / (d0 - d1)


@pytest.mark.parametrize("radii,p,k", CASES)
def test_two_body_contact_time_and_outgoing_velocities(radii, p, k):
    v = 0.3
    chain = cn.Chain.from_beads(list(radii), cn.STEEL, p=p, k=k)
    ref = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], p, v)
    tc = ref["contact_time"]
    scene = cn.Scene(chain, impact_velocity=v, t_end=1.6 * tc, n_out=4001,
                     quantities=("velocity", "overlap"))
    traj = cn.solve(scene, method="DOP853", rtol=1e-13)
    assert abs(_contact_release(traj) / tc - 1) <= 1e-6
    assert np.max(traj.overlap[:, 0]) == pytest.approx(ref["delta_max"], rel=1e-6)
    v_out = traj.velocity[-1]
    assert v_out[0] == pytest.approx(ref["v1_out"], abs=1e-6 * v)
    assert v_out[1] == pytest.approx(ref["v2_out"], rel=1e-6)


def test_hertz_contact_time_formula_matches_general_form():
    # DESIGN: t_c = 2.9433 (5 mu / (4 k))^(2/5) v^(-1/5) for p = 3/2
    m, k, v = 2.0e-3, 6.0e9, 0.2
    c = cn.two_body_collision(m, m, k, 1.5, v)
    mu = m / 2
    assert c["contact_time"] == pytest.approx(2.9433 * (5 * mu / (4 * k)) ** 0.4 * v ** -0.2, rel=2e-5)


def test_bead_bounces_off_rigid_wall_elastically():
    chain = cn.Chain.uniform(1, radius=4e-3, right_wall="rigid")
    v = 0.2
    ref = cn.two_body_collision(chain.mass[0], np.inf, chain.right_wall.k, 1.5, v)
    scene = cn.Scene(chain, impact_velocity=v, t_end=2 * ref["contact_time"], n_out=101)
    traj = cn.solve(scene, method="DOP853", rtol=1e-12)
    assert traj.velocity[-1, 0] == pytest.approx(-v, rel=1e-8)
    assert np.max(traj.displacement[:, 0]) == pytest.approx(ref["delta_max"], rel=1e-6)


def test_striker_is_the_same_as_a_struck_extra_bead():
    chain = cn.Chain.from_beads([4e-3, 2e-3], cn.STEEL)
    striker = cn.Striker(radius=3e-3, velocity=0.1)
    scene = cn.Scene(chain, striker=striker, t_end=4e-4, n_out=51)
    traj = cn.solve(scene, method="DOP853", rtol=1e-12)
    assert traj.bead.tolist() == [0, 1, 2]
    same = cn.Scene(cn.Chain.from_beads([3e-3, 4e-3, 2e-3], cn.STEEL), impact_velocity=0.1,
                    t_end=4e-4, n_out=51)
    ref = cn.solve(same, method="DOP853", rtol=1e-12)
    np.testing.assert_allclose(traj.velocity, ref.velocity, rtol=0, atol=1e-12)
    # all the energy ends up as kinetic energy of separated beads
    ke = 0.5 * (traj.velocity[-1] ** 2 * scene.model_chain.mass).sum()
    assert ke == pytest.approx(0.5 * striker.mass * 0.1**2, rel=1e-9)
