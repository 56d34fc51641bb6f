"""Cross-solver validation: every backend against one converged reference.

The methods and their settings come from ONE list, :data:`methods.METHODS`; a new
backend is validated by adding its entry there. Four scenes: (a) the paper's
container, (b) a uniform Hertz chain, (c) a precompressed chain against a rigid wall,
(d) a chain with p = 2.5.
"""

import numpy as np
import pytest
from conftest import T2, rel_max_error
from methods import METHODS, case_options, case_scene

import chainode as cn
from chainode.solvers import get_method

SCENES = {
    "container": lambda: cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201),
    "uniform": lambda: cn.Scene(cn.Chain.uniform(50, radius=4e-3), impact_velocity=0.2, t_end=6e-4, n_out=121),
    "precompressed_wall": lambda: cn.Scene(
        cn.Chain.uniform(40, radius=4e-3, right_wall="rigid", static_force=1.0),
        impact_velocity=0.2, t_end=1e-3, n_out=201),
    # k in N m^-2.5: peak forces (~10 N) like those of the Hertz chains at 0.2 m/s
    "p2.5": lambda: cn.Scene(cn.Chain.uniform(30, radius=4e-3, p=2.5, k=1e14), impact_velocity=0.2,
                             t_end=4e-4, n_out=101),
}

#: Bound on each scene as a fraction of the case's ``max_error``: the container amplifies
#: perturbations ~100x by T = 2, the other scenes do not.
SCENE_BOUND = {"container": 1.0, "uniform": 0.1, "precompressed_wall": 0.1, "p2.5": 0.1}

#: The reference: DOP853 at this tolerance, checked against CVODE Adams (another family).
REF_RTOL = 1e-13
CHECK_RTOL = 1e-12
#: Largest disagreement of the two reference solutions (measured: 4e-8 on the container, 2e-9 elsewhere).
REF_AGREEMENT = 1e-6

_refs: dict = {}


def reference(name):
    if name not in _refs:
        scene = SCENES[name]()
        _refs[name] = scene, cn.solve(scene, method="DOP853", rtol=REF_RTOL)
    return _refs[name]


def test_every_registered_method_is_validated():
    listed = [c.name.lower() for c in METHODS]
    assert len(listed) == len(set(listed)), "a method appears twice in tests/methods.py"
    # reduced models solve other equations; tests/test_reduced.py checks them against the full model
    registered = {m.lower() for m in cn.available_methods() if get_method(m).backend != "reduced"}
    assert registered - set(listed) == set(), "registered methods missing from tests/methods.py"
    assert set(listed) - registered == set(), "tests/methods.py lists methods that are not registered"


@pytest.mark.parametrize("scene_name", list(SCENES))
def test_reference_is_converged(scene_name):
    scene, ref = reference(scene_name)
    assert ref.stats.success and ref.energy_error < 1e-9
    other = cn.solve(scene, method="cvode-adams", rtol=CHECK_RTOL)
    assert rel_max_error(other.displacement, ref.displacement) < REF_AGREEMENT


@pytest.mark.parametrize("scene_name", list(SCENES))
@pytest.mark.parametrize("case", METHODS, ids=[c.name for c in METHODS])
def test_method_matches_the_reference(case, scene_name):
    scene, ref = reference(scene_name)
    run_scene = case_scene(case, scene)
    n = run_scene.times.size
    np.testing.assert_array_equal(run_scene.times, scene.times[:n])
    traj = cn.solve(run_scene, method=case.name, **case_options(case, run_scene))
    assert traj.stats.success and not traj.stats.suspect
    bound = case.max_error * SCENE_BOUND[scene_name]
    err = rel_max_error(traj.displacement, ref.displacement[:n])
    assert err < bound, f"{case.name} on {scene_name}: displacement error {err:.3g} >= {bound:.3g}"
    assert traj.energy_error < bound
