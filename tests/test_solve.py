"""The solve() contract: statistics, the energy self-check, failure handling."""

import warnings

import numpy as np
import pytest

import chainode as cn


def test_loose_tolerance_success_is_flagged_suspect(container_scene):
    with pytest.warns(cn.SuspectResultWarning, match="energy_bound"):
        traj = cn.solve(container_scene, method="RK45", rtol=1e-2)
    assert traj.stats.success and traj.stats.suspect
    assert traj.stats.energy_error == traj.energy_error > 1e-3


def test_tight_tolerance_is_not_suspect(container_scene):
    with warnings.catch_warnings():
        warnings.simplefilter("error", cn.SuspectResultWarning)
        traj = cn.solve(container_scene, method="RK45", rtol=1e-8)
    assert not traj.stats.suspect and traj.stats.energy_error < 1e-4


def test_energy_bound_is_checked_and_can_be_switched_off(container_scene):
    with pytest.raises(ValueError, match="^energy_bound"):
        cn.solve(container_scene, method="RK45", energy_bound=-1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", cn.SuspectResultWarning)
        traj = cn.solve(container_scene, method="RK45", rtol=1e-2, energy_bound=None)
    assert not traj.stats.suspect


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_rhs_calls_are_counted_and_rejections_consistent(container_scene, method):
    traj = cn.solve(container_scene, method=method, rtol=1e-6)
    s = traj.stats
    stages = {"DOP853": 12, "RK45": 6}[method]
    # every attempt costs `stages` calls, plus one initial call and the step-size guess;
    # DOP853's dense output costs 3 more per step that reaches an output time
    attempts = s.nsteps + s.nreject
    dense = 3 * s.nsteps if method == "DOP853" else 0
    assert stages * attempts <= s.nrhs <= stages * attempts + dense + 3
    assert s.nrhs == s.extra["scipy_nfev"] or method == "DOP853"
    assert s.wall_time > 0 and s.t_reached == pytest.approx(container_scene.t_end)


def test_lsoda_and_radau_use_the_analytic_jacobian():
    scene = cn.Scene(cn.Chain.uniform(20), impact_velocity=0.2, t_end=2e-4, n_out=5)
    radau = cn.solve(scene, method="Radau", rtol=1e-6)
    assert radau.stats.njac > 0 and radau.stats.njac == radau.stats.extra["scipy_njev"]
    # LSODA stays on its non-stiff Adams branch here; any Jacobian it asks for is ours
    lsoda = cn.solve(scene, method="LSODA", rtol=1e-6)
    assert lsoda.stats.njac == lsoda.stats.extra["scipy_njev"]
    # and the answer is right: against DOP853 at rtol 1e-12, a global error within 1000 rtol
    ref = cn.solve(scene, method="DOP853", rtol=1e-12)
    scale = np.max(np.abs(ref.displacement))
    for t in (radau, lsoda):
        assert np.max(np.abs(t.displacement - ref.displacement)) < 1e-3 * scale, t.stats.method
        assert t.energy_error < 1e-4, t.stats.method
