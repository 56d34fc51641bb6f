"""The global error estimate: it fires on the runs that fool the energy check, and only on them."""

import warnings

import numpy as np
import pytest

import chainode as cn

LIGHT = cn.Material(203e9, 0.30, 7800.0 / 1e6, name="light")      # steel, 10^6 times lighter
DENSE = cn.Material(203e9, 0.30, 7800.0 * 1e4, name="dense")      # steel, 10^4 times denser


def dimer_scene(t_end=6e-5):
    """20 beads alternating steel and a material 10^6 times lighter (radius 4 mm), struck at 0.2 m/s."""
    chain = cn.Chain.from_beads([4e-3] * 20, [cn.STEEL if i % 2 == 0 else LIGHT for i in range(20)])
    return cn.Scene(chain, impact_velocity=0.2, t_end=t_end, n_out=61)


def heavy_scene():
    """40 steel beads whose first is 10^4 times denser (it holds ~99.9 % of the energy), one traverse."""
    chain = cn.Chain.from_beads([4e-3] * 40, [DENSE] + [cn.STEEL] * 39)
    return cn.Scene(chain, impact_velocity=0.2, t_end=5.5e-4, n_out=101)


def walls_scene(traversals):
    """20 steel beads between two same-material walls, for a number of traversals (~2.96e-4 s each)."""
    chain = cn.Chain.uniform(20, left_wall="same", right_wall="same")
    return cn.Scene(chain, impact_velocity=0.2, t_end=traversals * 2.96e-4, n_out=201)


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_verlet_on_the_light_dimer_is_flagged_and_dp5_is_not():
    scene = dimer_scene()
    with pytest.warns(cn.SuspectResultWarning, match="estimated global error"):
        run = cn.solve(scene, "verlet", verify=True)
    assert run.stats.success and run.energy_error < 1e-6          # the energy check passes ...
    est = run.error_estimate
    assert est.exceeds and run.stats.suspect                       # ... the estimate does not
    truth = cn.solve(scene, "dp5", rtol=1e-11)
    true_v = rel(run.velocity, truth.velocity)
    assert true_v > 0.05 and est.velocity == pytest.approx(true_v, rel=0.2)   # and it is the true error
    assert est.check_method == "verlet" and est.check_dt == pytest.approx(run.stats.extra["dt"] / 10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        good = cn.solve(scene, "dp5", rtol=1e-9, verify=True)
    assert not good.error_estimate.exceeds and not good.stats.suspect
    assert good.error_estimate.velocity < 1e-4


def test_heavy_first_bead_at_loose_rtol_is_flagged():
    scene = heavy_scene()
    with pytest.warns(cn.SuspectResultWarning):
        run = cn.solve(scene, "dp5", rtol=1e-3, verify=True)
    assert run.energy_error < 1e-4 < run.error_estimate.velocity
    truth = cn.solve(scene, "dp5", rtol=1e-11)
    assert run.error_estimate.velocity == pytest.approx(rel(run.velocity, truth.velocity), rel=0.2)
    assert any(r.startswith("velocity") for r in run.error_estimate.reasons)
    tight = cn.solve(scene, "dp5", rtol=1e-8, verify=True)
    est = tight.error_estimate
    assert not est.exceeds and est.velocity < 1e-5 and est.arrival_relative < 1e-5


def test_walls_run_past_its_horizon_is_flagged():
    """cvode-adams at rtol 1e-6: fine for one traverse, lost after ten, though the energy passes."""
    with pytest.warns(cn.SuspectResultWarning):
        long = cn.solve(walls_scene(10), "cvode-adams", rtol=1e-6, verify=True)
    assert long.energy_error < cn.solvers.api.ENERGY_BOUND
    assert long.error_estimate.exceeds and long.error_estimate.displacement > 0.1
    short = cn.solve(walls_scene(1), "cvode-adams", rtol=1e-6, verify=True)
    assert not short.error_estimate.exceeds and short.error_estimate.displacement < 1e-3


def test_a_second_method_and_the_bound():
    scene = walls_scene(1)
    run = cn.solve(scene, "dp5", rtol=1e-6)
    est = cn.verify(run, method="DOP853", rtol=1e-10)
    assert est.check_method == "DOP853" and est.check_rtol == 1e-10 and not est.exceeds
    assert cn.verify(run, bound=est.displacement / 2).exceeds          # the bound is the user's
    with pytest.warns(cn.SuspectResultWarning):
        flagged = cn.solve(scene, "dp5", rtol=1e-6, verify={"bound": est.displacement / 2})
    assert flagged.error_estimate.bound == est.displacement / 2
    assert run.error_estimate is None                                  # no check unless asked
    d = est.to_dict()
    assert d["check_method"] == "DOP853" and d["exceeds"] is False


def test_bad_verify_arguments_name_themselves():
    scene = walls_scene(0.2)
    run = cn.solve(scene, "dp5", rtol=1e-6)
    with pytest.raises(cn.InputError, match=r"^verify: 'tolerance' is not an option"):
        cn.solve(scene, "dp5", verify={"tolerance": 1})
    with pytest.raises(cn.InputError, match=r"^verify: expected True"):
        cn.solve(scene, "dp5", verify="yes")
    with pytest.raises(cn.InputError, match=r"^factor:"):
        cn.verify(run, factor=0.5)
    with pytest.raises(cn.InputError, match=r"^bound:"):
        cn.verify(run, bound=-1)
    with pytest.raises(cn.InputError, match=r"^traj:"):
        cn.verify(scene)
    with pytest.raises(cn.InputError, match=r"^dt: give the step"):
        cn.verify(run, method="verlet")
    # a check no tighter than the run would estimate an error of zero: refused, with the remedy
    with pytest.raises(cn.InputError, match=r"^rtol: the check must be tighter than the run .*method="):
        cn.verify(cn.solve(scene, "dp5", rtol=1e-13))
    with pytest.raises(cn.InputError, match=r"^rtol: the check must be tighter"):
        cn.verify(run, rtol=1e-6)
    assert cn.verify(run, rtol=1e-9).check_rtol == 1e-9
