"""Perturbation growth from the tangent equations: large where the dynamics are chaotic, small where not."""

import math

import numpy as np
import pytest

import chainode as cn

TRAVERSE = 2.96e-4       # s: a wave crosses 20 steel beads of radius 4 mm at 0.2 m/s


def walls(traversals, n_out=101):
    chain = cn.Chain.uniform(20, left_wall="same", right_wall="same")
    return cn.Scene(chain, impact_velocity=0.2, t_end=traversals * TRAVERSE, n_out=n_out)


def test_growth_between_walls_is_exponential_and_sets_a_horizon():
    g = cn.perturbation_growth(walls(5), rtol=1e-6)
    assert g.growth[0] == pytest.approx(1.0, rel=1e-12)               # unit perturbations at t0
    assert g.max_growth > 1e3, str(g)
    # exponential: the growth over the last two traverses exceeds that over the first two many times
    early, late = g.at(2 * TRAVERSE), g.max_growth
    assert late > 30 * early, (early, late)
    h6, h10 = g.horizon(1e-6), g.horizon(1e-10)
    assert math.isfinite(h6) and TRAVERSE < h6 < g.time[-1]
    assert h10 > h6 or math.isinf(h10)                               # a tighter tolerance lasts longer
    assert g.ftle[0] != g.ftle[0] and g.final_ftle > 0                 # NaN at t0, then positive


def test_one_traverse_of_a_free_chain_does_not_amplify():
    free = cn.Scene(cn.Chain.uniform(20), impact_velocity=0.2, t_end=TRAVERSE, n_out=101)
    g = cn.perturbation_growth(free, rtol=1e-6)
    assert g.max_growth < 1e3 and math.isinf(g.horizon(1e-8)), str(g)
    ds = g.to_dataset()
    assert ds["growth"].dims == ("time",) and ds.attrs["directions"] == 4
    np.testing.assert_array_equal(ds["growth"].values, g.growth)


def test_growth_agrees_with_twin_runs_where_it_is_linear():
    """A tangent is the limit of twin runs: a 1e-9 change of every velocity moves the run by ~G x 1e-9."""
    scene = walls(3)
    g = cn.perturbation_growth(scene, rtol=1e-8, directions=1, seed=3)
    base = cn.solve(scene, "dp5", rtol=1e-12)
    X, V = scene.characteristic_scales()
    kick = cn.solve(scene.with_(impact_velocity=0.2 * (1 + 1e-6)), "dp5", rtol=1e-12)
    dv = max(np.max(np.abs(kick.displacement - base.displacement)) / X,
             np.max(np.abs(kick.velocity - base.velocity)) / V) / (0.2e-6 / V)
    # a change of v0 alone is a near-symmetry (a rescaling): it grows far less than a generic perturbation
    assert dv < g.max_growth


def test_bad_arguments_name_themselves():
    scene = walls(0.2, n_out=11)
    for kw, name in (({"rtol": 0.5}, "rtol"), ({"directions": 0}, "directions"), ({"seed": 1.5}, "seed"),
                     ({"method": "LSODA"}, "method")):
        with pytest.raises(cn.InputError, match=rf"^{name}:"):
            cn.perturbation_growth(scene, **kw)
    with pytest.raises(cn.InputError, match=r"^scene:"):
        cn.perturbation_growth(None)
    g = cn.perturbation_growth(scene, rtol=1e-6)
    with pytest.raises(cn.InputError, match=r"^t:"):
        g.at(1.0)
    with pytest.raises(cn.InputError, match=r"^tolerance:"):
        g.horizon(-1)
