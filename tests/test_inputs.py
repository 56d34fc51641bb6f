"""Every argument is checked: bad input gives an error that names it."""

import math

import numpy as np
import pytest

import chainode as cn

STEEL = cn.STEEL


@pytest.mark.parametrize("build,name", [
    (lambda: cn.Material(-1.0, 0.3, 7800.0), "youngs_modulus"),
    (lambda: cn.Material(0.0, 0.3, 7800.0), "youngs_modulus"),
    (lambda: cn.Material(math.nan, 0.3, 7800.0), "youngs_modulus"),
    (lambda: cn.Material(2e11, 0.5, 7800.0), "poisson_ratio"),
    (lambda: cn.Material(2e11, -1.0, 7800.0), "poisson_ratio"),
    (lambda: cn.Material(2e11, 0.3, 0.0), "density"),
    (lambda: cn.Material(2e11, 0.3, math.inf), "density"),
    (lambda: cn.Chain.from_beads([], STEEL), "radii"),
    (lambda: cn.Chain.from_beads([1e-3, 0.0], STEEL), "radii"),
    (lambda: cn.Chain.from_beads([1e-3, -1e-3], STEEL), "radii"),
    (lambda: cn.Chain.from_beads([1e-3, math.nan], STEEL), "radii"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, p=0.9, k=1e9), "p"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, p=0.5, k=1e9), "p"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, p=math.inf, k=1e9), "p"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, p=2.0), "k"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, k=-5.0), "k"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, k=math.nan), "k"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], [STEEL]), "materials"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, right_wall="steel"), "right_wall"),
    (lambda: cn.Chain.from_beads([1e-3, 1e-3], STEEL, left_wall=-1.0), "left_wall"),
    (lambda: cn.Chain.uniform(0), "n_beads"),
    (lambda: cn.Chain.uniform(3, radius=math.nan), "radius"),
    (lambda: cn.Chain.uniform(3, static_force=-1.0), "static_force"),
    (lambda: cn.Chain.uniform(3, static_force=math.nan), "static_force"),
    (lambda: cn.Chain.container(0, 0, 0), "n_left"),
    (lambda: cn.Chain.uniform(3).static_force_for_overlap(1e-7, contact=5), "contact"),
    (lambda: cn.Chain.uniform(3).static_force_for_overlap(1e-7, contact="right_wall"), "contact"),
    (lambda: cn.Chain(radius=[1e-3], mass=[0.0], k=[], p=1.5), "mass"),
])
def test_model_inputs_are_checked(build, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        build()


CHAIN = cn.Chain.uniform(5)


@pytest.mark.parametrize("kwargs,name", [
    ({"t_end": 0.0}, "t_end"),
    ({"t_end": -1e-3}, "t_end"),
    ({"t_end": math.inf}, "t_end"),
    ({"t_end": 1e-3, "t_start": 2e-3}, "t_end"),
    ({"impact_velocity": math.nan}, "impact_velocity"),
    ({"t_out": [0.0, 2e-3]}, "t_out"),
    ({"t_out": [-1e-4, 1e-4]}, "t_out"),
    ({"t_out": [2e-4, 1e-4]}, "t_out"),
    ({"t_out": []}, "t_out"),
    ({"n_out": 1}, "n_out"),
    ({"n_out": 10.5}, "n_out"),
    ({"beads": [0]}, "beads"),
    ({"beads": [6]}, "beads"),
    ({"beads": [1, 1]}, "beads"),
    ({"beads": []}, "beads"),
    ({"quantities": ("displacement", "acceleration")}, "quantities"),
    ({"quantities": "displacement"}, "quantities"),
    ({"striker": cn.Striker(radius=1e-3, velocity=0.1), "chain": cn.Chain.uniform(3, left_wall="same")},
     "striker"),
])
def test_scene_inputs_are_checked(kwargs, name):
    kw = {"chain": CHAIN, "impact_velocity": 0.1, "t_end": 1e-3} | kwargs
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        cn.Scene(**kw)


SCENE = cn.Scene(CHAIN, impact_velocity=0.1, t_end=1e-4, n_out=5)


@pytest.mark.parametrize("kwargs,name", [
    ({"method": "Euler"}, "method"),
    ({"method": "DOP853", "rtol": 0.0}, "rtol"),
    ({"method": "DOP853", "rtol": 1.5}, "rtol"),
    ({"method": "DOP853", "rtol": math.nan}, "rtol"),
    ({"method": "DOP853", "rtol": 1e-16}, "rtol"),
    ({"method": "DOP853", "atol": -1.0}, "atol"),
    ({"method": "DOP853", "atol": np.ones(3)}, "atol"),
    ({"method": "DOP853", "max_stepsize": 1e-6}, "max_stepsize"),
    ({"method": "RK45", "max_step": -1e-6}, "max_step"),
    ({"method": "RK45", "first_step": math.nan}, "first_step"),
    ({"method": "RK45", "max_num_steps": 0}, "max_num_steps"),
])
def test_solve_inputs_are_checked(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        cn.solve(SCENE, **kwargs)


def test_solve_needs_a_scene():
    with pytest.raises(ValueError, match="^scene"):
        cn.solve("not a scene")


def test_bad_unit_kind_is_named():
    with pytest.raises(ValueError, match="^kind"):
        cn.PROGRAM_UNITS.scale("temperature")


def test_failed_solve_raises_with_partial_trajectory_or_returns_it():
    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=2e-3, n_out=11)
    with pytest.raises(cn.SolverError, match="max_num_steps") as info:
        cn.solve(scene, method="DOP853", rtol=1e-8, max_num_steps=50)
    traj = info.value.trajectory
    assert traj is not None and not traj.stats.success
    assert traj.stats.nsteps == 50
    assert np.isnan(traj.displacement[-1]).all() and np.isfinite(traj.displacement[0]).all()
    assert 0 < info.value.t_reached < 2e-3
    back = cn.solve(scene, method="DOP853", rtol=1e-8, max_num_steps=50, raise_on_failure=False)
    assert not back.stats.success and back.stats.status == -3


def test_array_errors_print_the_bad_entry_as_a_plain_number():
    import chainode as cn

    with pytest.raises(cn.InputError, match=r"gap: every entry must be >= 0 \(in m\); entry 1 is -2e-06$"):
        cn.Chain.uniform(3, gap=[1e-6, -2e-6])
