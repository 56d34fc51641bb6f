"""Dissipative contact laws through every method: restitution against the literature, p = 1 exact."""


import numpy as np
import pytest

import chainode as cn

RADIUS = 4e-3


def _pair(law, v, p=1.5, k=None, n_out=3):
    chain = cn.Chain.uniform(2, radius=RADIUS, law=law, p=p, k=k)
    tc = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], p, v)["contact_time"]
    return chain, cn.Scene(chain, impact_velocity=v, t_end=1.5 * tc, n_out=n_out)


def _restitution(traj, v):
    return (traj.velocity[-1, 1] - traj.velocity[-1, 0]) / v


@pytest.mark.parametrize("v", [0.01, 0.3, 10.0])
def test_viscoelastic_restitution_follows_the_series(v):
    """e(v) of the viscoelastic law: the reduced equation to 1e-8, the series to its truncation order."""
    law = cn.ViscoelasticHertz(damping_time=4e-7)
    chain, scene = _pair(law, v)
    e = _restitution(cn.solve(scene, method="dp5", rtol=1e-11, energy_bound=None), v)
    eps = cn.viscoelastic_epsilon(4e-7, chain.k[0], chain.mass[0] / 2, v)
    assert 0.02 < eps < 0.2                                   # a range where the series is meaningful
    assert e == pytest.approx(cn.dimensionless_restitution(eps), abs=1e-8)
    series = cn.restitution_series(eps)
    assert abs(e - series) < cn.clipping_gain(eps) + 0.7 * eps**3
    assert abs(e - cn.restitution_series(eps, order=1)) > 0.5 * eps**2          # the second term is seen


def test_dashpot_on_a_linear_spring_is_the_exact_damped_oscillator():
    k, c = 1e6, 3.0
    for clipped_c in (c, 12.0):
        chain, scene = _pair(cn.Dashpot(c=clipped_c), 0.2, p=1.0, k=k)
        e = _restitution(cn.solve(scene, method="dp5", rtol=1e-11, energy_bound=None), 0.2)
        zeta = cn.damping_ratio(clipped_c, k, chain.mass[0] / 2)
        assert e == pytest.approx(cn.dashpot_restitution(zeta, clipped=True), abs=1e-8)
        assert abs(e - cn.dashpot_restitution(zeta)) > 1.5 * zeta**2 * cn.dashpot_restitution(zeta)
    # p = 1: the restitution does not depend on the impact speed
    es = [_restitution(cn.solve(_pair(cn.Dashpot(c=c), v, p=1.0, k=k)[1], method="dp5", rtol=1e-11,
                                energy_bound=None), v) for v in (0.01, 1.0)]
    assert es[0] == pytest.approx(es[1], abs=1e-8)


def test_calibrated_constant_gives_the_restitution_in_the_chain():
    chain = cn.Chain.uniform(2, radius=RADIUS)
    mu = chain.mass[0] / 2
    for cls in (cn.ViscoelasticHertz, cn.Dashpot, cn.HuntCrossley):
        law = cls.from_restitution(0.85, 0.5, chain.k[0], mu)
        _, scene = _pair(law, 0.5)
        e = _restitution(cn.solve(scene, method="dp5", rtol=1e-11, energy_bound=None), 0.5)
        assert e == pytest.approx(0.85, abs=1e-7), cls.__name__


def test_bad_damping_parameters_name_the_argument():
    with pytest.raises(cn.InputError, match="^damping_time: .*>= 0"):
        cn.ViscoelasticHertz(damping_time=-1e-7)
    with pytest.raises(cn.InputError, match="^c: "):
        cn.Dashpot(c=float("nan"))
    with pytest.raises(cn.InputError, match="^chi: "):
        cn.HuntCrossley(chi="x")
    with pytest.raises(cn.InputError, match="^law: unknown contact law 'viscous'"):
        cn.Chain.uniform(3, law={"name": "viscous", "c": 1.0})
    with pytest.raises(cn.InputError, match="^law: the 'dashpot' law has no constant"):
        cn.Chain.uniform(3, law={"name": "dashpot", "gamma": 1.0})
    with pytest.raises(cn.InputError, match="^poisson_ratio"):
        cn.ViscoelasticHertz.from_material(1e9, 0.0, 1.0, 1.0)


# ---------------------------------------------------------------- energy balance, every method
from methods import METHODS, check_dissipative_run  # noqa: E402


def _lossy_scene():
    laws = [cn.ViscoelasticHertz(damping_time=1e-6)] * 5 + [cn.Dashpot(c=4.0)] * 3 + [cn.HuntCrossley(chi=0.2)] * 3
    chain = cn.Chain.uniform(12, radius=RADIUS, law=laws, gap=[0.0] * 8 + [2e-7] * 3)
    return cn.Scene(chain, impact_velocity=0.4, t_end=1.2e-4, n_out=61)


@pytest.fixture(scope="module")
def lossy_reference():
    scene = _lossy_scene()
    return scene, cn.solve(scene, method="DOP853", rtol=1e-12)


@pytest.mark.parametrize("case", METHODS, ids=[c.name for c in METHODS])
def test_energy_balance_and_agreement_on_every_method(case, lossy_reference):
    scene, ref = lossy_reference
    check_dissipative_run(case, scene, ref, min_loss=0.05, loss_tol=1e-5)


def test_suspect_flag_fires_on_a_bad_dissipative_run(lossy_reference):
    scene, ref = lossy_reference
    assert ref.energy_error < 1e-8 and not ref.stats.suspect
    with pytest.warns(cn.SuspectResultWarning, match="energy"):
        bad = cn.solve(scene, method="RK45", rtol=1e-2)
    assert bad.stats.suspect and bad.energy_error > 1e-3


def test_verlet_for_velocity_dependent_forces_is_second_order(lossy_reference):
    scene, ref = lossy_reference
    tc = cn.two_body_collision(scene.chain.mass[0], scene.chain.mass[1], scene.chain.k[0], 1.5, 0.4)["contact_time"]
    errs = []
    for n in (400, 800):
        traj = cn.solve(scene, method="verlet", dt=tc / n)
        errs.append(traj.energy_error)
    assert 3.3 < errs[0] / errs[1] < 4.7                             # balance error ∝ dt²


def test_damping_breaks_the_collapse_and_scaling_it_restores_it():
    chain = cn.Chain.container(n_left=5, n_middle=10, n_right=5, law=cn.ViscoelasticHertz(damping_time=1e-7))
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=2e-4, n_out=101)
    fixed = cn.collapse_residual(cn.lambda_sweep(scene, (1, 8), method="dp5", rtol=1e-11)).max
    scaled = cn.collapse_residual(cn.lambda_sweep(scene, (1, 8), method="dp5", rtol=1e-11, scale_damping=True)).max
    assert fixed > 1e-3 and scaled < 1e-8
    fast = cn.scaled_scene(scene, 32.0, scale_damping=True)
    assert fast.chain.law.damping_time == pytest.approx(1e-7 / 2, rel=1e-12)          # λ^(−1/5) = 1/2


def test_loose_chain_contact_closes_after_the_gap():
    chain = cn.Chain.uniform(2, radius=RADIUS, gap=1e-6)
    tc = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], 1.5, 0.1)["contact_time"]
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=1e-5 + 1.5 * tc, n_out=801, quantities=("velocity", "force"))
    traj = cn.solve(scene, method="dp5", rtol=1e-10)
    on = traj.time[traj.force[:, 0] > 0]
    h = traj.time[1] - traj.time[0]
    assert abs(on[0] - 1e-5) <= h and abs((on[-1] - on[0]) - tc) <= 2 * h
    np.testing.assert_allclose(traj.velocity[-1], [0.0, 0.1], atol=1e-9)
    assert cn.Chain.from_dict(chain.to_dict()).gap.tolist() == [1e-6]
    with pytest.raises(cn.InputError, match="^gap: contact 2 .*preloaded"):
        cn.Chain.uniform(3, gap=[0.0, 1e-6], static_force=1.0)
    with pytest.raises(cn.InputError, match="^gap: "):
        cn.Chain.uniform(3, gap=-1e-6)
