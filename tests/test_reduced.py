"""Reduced models (binary-collision approximation, linearised chain) against exact answers and the full model."""

import math

import numpy as np
import pytest

import chainode as cn
from chainode.reduced import valid_range
from chainode.reduced.twobody import collision_curve

ALL = ("displacement", "velocity", "force", "overlap", "energy")


def test_collision_curve_is_the_exact_two_body_solution():
    for p in (1.5, 2.5):
        c = collision_curve(p)
        assert c.peak_error < 1e-11
        u, du = c(np.array([c.s_half, c.duration]))
        assert u[0] == pytest.approx(1.0, abs=1e-11) and du[0] == pytest.approx(0.0, abs=1e-10)
        assert u[1] == 0.0 and du[1] == -1.0


def test_bca_is_exact_for_two_beads():
    scene = cn.Scene(cn.Chain.from_beads([4e-3, 2e-3]), impact_velocity=0.3, t_end=5e-5, n_out=301, quantities=ALL)
    b = cn.solve(scene, method="bca")
    f = cn.solve(scene, method="DOP853", rtol=1e-12)
    assert np.abs(b.displacement - f.displacement).max() < 1e-9 * np.abs(f.displacement).max()
    assert np.abs(b.velocity - f.velocity).max() < 1e-9 * 0.3
    assert np.abs(b.force - f.force).max() < 1e-8 * f.force.max()
    assert b.energy_error < 1e-10 and b.stats.nsteps == 1 and b.stats.method == "bca"
    m1, m2 = scene.chain.mass
    np.testing.assert_allclose(b.velocity[-1], [(m1 - m2) / (m1 + m2) * 0.3, 2 * m1 / (m1 + m2) * 0.3], rtol=1e-12)


def test_bca_wall_bounce_lasts_the_contact_time():
    chain = cn.Chain.uniform(1, right_wall="rigid")
    c = cn.two_body_collision(chain.mass[0], math.inf, chain.right_wall.k, 1.5, 0.2)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=1.5 * c["contact_time"], n_out=3001)
    b = cn.solve(scene, method="bca")
    moving_back = b.time[np.flatnonzero(b.velocity[:, 0] <= -0.2 * (1 - 1e-12))[0]]
    assert moving_back == pytest.approx(c["contact_time"], rel=1e-3)
    assert b.displacement.max() == pytest.approx(c["delta_max"], rel=1e-6)


def test_bca_validity_fires_on_uniform_and_not_on_strong_backward_taper():
    errs = {}
    for q in (0.0, 0.6):
        chain = cn.tapered_chain(8, taper=q, direction="backward")
        scene = cn.Scene(chain, impact_velocity=0.2, t_end=2e-4, n_out=401)
        b, f = cn.solve(scene, method="bca"), cn.solve(scene, method="dp5", rtol=1e-10)
        errs[q] = np.abs(b.displacement - f.displacement).max() / np.abs(f.displacement).max()
        assert b.energy_error < 1e-10
    assert errs[0.0] > 0.2 and errs[0.6] < 0.01


def test_linear_model_is_the_exact_solution_of_the_linearised_equations():
    from scipy.linalg import expm

    from chainode.reduced.linear import stiffness

    chain = cn.Chain.from_beads([3e-3, 2e-3, 4e-3], left_wall="same", static_force=2.0)
    scene = cn.Scene(chain, impact_velocity=0.01, t_end=3e-5, n_out=7)
    lin = cn.solve(scene, method="linear")
    kap, kl, kr = stiffness(chain)
    K = np.diag(np.r_[kap, 0] + np.r_[0, kap] + [kl, 0, kr]) - np.diag(kap, 1) - np.diag(kap, -1)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-K / chain.mass[:, None], np.zeros((3, 3))]])
    z0 = np.r_[0, 0, 0, 0.01, 0, 0]
    X = np.array([(expm(A * t) @ z0)[:3] for t in scene.times])
    assert np.abs(lin.displacement - X).max() < 1e-10 * np.abs(X).max()
    assert lin.energy_error < 1e-12


def test_linear_model_free_chain_keeps_its_rigid_mode_and_momentum():
    chain = cn.Chain.uniform(12, static_force=5.0)                # pushed at both ends, no walls
    scene = cn.Scene(chain, impact_velocity=1e-3, t_end=2e-4, n_out=41)
    lin = cn.solve(scene, method="linear")
    p = lin.velocity @ chain.mass
    np.testing.assert_allclose(p, chain.mass[0] * 1e-3, rtol=1e-10)


def test_linear_validity_fires_at_weak_loading_and_not_at_strong():
    ds = cn.linear_validity((0.1, 100.0), n_beads=12, repeats=1, n_out=101)
    e = ds.displacement.values
    assert e[0] > 0.3 and e[1] < 0.01
    assert valid_range(ds) == (100.0, 100.0) and ds.attrs["valid_from"] == 100.0
    assert np.isnan(valid_range(ds, tolerance=1e-9)[0])


@pytest.mark.parametrize("method, chain, name", [
    ("bca", cn.Chain.uniform(3, right_wall="same", static_force=1.0), "method: the binary-collision"),
    ("linear", cn.Chain.uniform(3), "method: the linearised chain needs a precompressed"),
])
def test_reduced_models_refuse_scenes_outside_their_model(method, chain, name):
    with pytest.raises(cn.InputError, match=name):
        cn.solve(cn.Scene(chain, impact_velocity=0.1, t_end=1e-5), method=method)


def test_reduced_models_go_into_datasets_like_any_solver():
    scene = cn.Scene(cn.tapered_chain(6, taper=0.2), impact_velocity=0.1, t_end=1e-4, n_out=21)
    ds = cn.to_dataset([cn.solve(scene, method="bca")])
    assert ds.attrs["solver_method"] == "bca" and ds.displacement.shape == (1, 21, 6)
    assert {"bca", "linear"} <= set(cn.available_methods())
    with pytest.raises(cn.InputError, match="^max_collisions"):
        cn.solve(scene, method="bca", max_collisions=0)


def test_reduced_models_report_through_the_shared_result_codes():
    scene = cn.Scene(cn.tapered_chain(6, taper=0.2), impact_velocity=0.1, t_end=1e-4, n_out=21)
    ok = cn.solve(scene, method="bca")
    assert ok.stats.success and ok.stats.extra["result"] == "SUCCESSFUL"
    short = cn.solve(scene, method="bca", max_collisions=1, raise_on_failure=False)
    assert not short.stats.success and short.stats.extra["result"] == "MAX_STEPS_REACHED"
    assert short.stats.status == int(cn.solvers.Result.MAX_STEPS_REACHED)
    assert "max_collisions" in short.stats.message and short.stats.t_reached < scene.t_end
    with pytest.raises(cn.SolverError, match="max_collisions"):
        cn.solve(scene, method="bca", max_collisions=1)
    ds = cn.to_dataset([ok, short], lam=[1.0, 2.0])
    assert list(ds.result.values) == ["SUCCESSFUL", "MAX_STEPS_REACHED"]
    lin = cn.solve(cn.Scene(cn.Chain.uniform(8, right_wall="same", static_force=5.0), impact_velocity=1e-4,
                            t_end=1e-5, n_out=11), method="linear")
    assert lin.stats.success and lin.stats.extra["result"] == "SUCCESSFUL"
