"""The Python side of a solve: what a scene computes once, and what the recorder copies."""

import math
import pickle

import numpy as np
import pytest

import chainode as cn
from chainode import contacts
from chainode.contact_validity import energy_strain_bound, scene_strain_limits, strain_limits
from chainode.errors import InputError


def _scene(**kw):
    return cn.Scene(cn.Chain.container(4, 6, 4), impact_velocity=0.2, t_end=4e-5, n_out=11, **kw)


def test_a_scene_builds_its_kernel_arrays_once():
    scene = _scene()
    P = scene.kernel_params()
    assert scene.kernel_params() is P
    fresh = scene.model_chain.kernel_params()
    for name in ("inv_mass", "delta0", "law", "par", "wall", "wall_delta0", "external", "drag"):
        np.testing.assert_array_equal(getattr(P, name), getattr(fresh, name))
    assert scene.characteristic_scales() is scene.characteristic_scales()


def test_a_changed_or_unpickled_scene_starts_without_the_memo():
    scene = _scene()
    before = len(pickle.dumps(scene))
    P = scene.kernel_params()
    assert len(pickle.dumps(scene)) == before           # the memo is not pickled
    assert scene._memo                                   # ... though this scene holds it
    back = pickle.loads(pickle.dumps(scene))
    assert back._memo == {}                              # an unpickled scene starts without it
    np.testing.assert_array_equal(back.kernel_params().inv_mass, P.inv_mass)
    other = scene.with_(impact_velocity=0.3)
    assert other.kernel_params() is not P
    assert other.characteristic_scales()[1] == 0.3


def test_a_striker_scene_keeps_one_model_chain():
    striker = cn.Striker(radius=4e-3, velocity=0.2)
    scene = cn.Scene(cn.Chain.uniform(5), striker=striker, t_end=4e-5, n_out=5)
    assert scene.model_chain is scene.model_chain
    assert scene.model_chain.n_beads == 6


def test_scene_strain_limits_match_and_bad_bounds_fail_every_time():
    scene = _scene()
    for bound in ("law", 0.05, 1):
        got, want = scene_strain_limits(scene, bound), strain_limits(scene.model_chain, bound)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:] == want[1:] or all(math.isnan(a) and math.isnan(b) for a, b in zip(got[1:], want[1:]))
    assert scene_strain_limits(scene, "law") is scene_strain_limits(scene, "law")
    assert not scene_strain_limits(scene, "law")[0].flags.writeable
    for bad in ("max", "max", True, True, -1.0, [0.1]):
        with pytest.raises(InputError, match="strain_bound"):
            scene_strain_limits(scene, bad)


def test_energy_strain_bound_is_kept_only_for_the_scenes_own_arrays():
    from chainode import kernel

    scene = _scene()
    own = energy_strain_bound(scene)
    assert energy_strain_bound(scene, scene.kernel_params()) is own
    general = energy_strain_bound(scene, kernel.generalise(scene.kernel_params()))
    assert general is not own
    np.testing.assert_allclose(general[0], own[0], rtol=1e-14)


def test_the_hertz_potential_is_the_power_law_potential():
    k = 5.4e9
    for d in (1e-9, 3.7e-7, 2e-6, 1.0):
        assert contacts.power_law_potential(k, 1.5, d) == pytest.approx(k * d**2.5 / 2.5, rel=4e-16)
    assert contacts.power_law_potential(k, 1.5, -1e-9) == 0.0


@pytest.mark.parametrize("beads", [None, [3, 4, 5], [1, 7, 14], [14]])
def test_recorded_beads_are_the_states_columns(beads):
    full = cn.solve(_scene(), "dp5", rtol=1e-8)
    part = cn.solve(_scene(beads=beads, quantities=("displacement", "velocity", "force", "overlap")), "dp5",
                    rtol=1e-8)
    cols = np.arange(14) if beads is None else np.array(beads) - 1
    np.testing.assert_array_equal(part.displacement, full.displacement[:, cols])
    np.testing.assert_array_equal(part.velocity, full.velocity[:, cols])
    np.testing.assert_array_equal(part.contact, [c + 1 for c in cols if c < 13])
    assert part.force.shape == (11, len([c for c in cols if c < 13]))


def test_the_a_priori_validity_is_kept_per_scene_and_bound():
    scene = _scene()
    a = cn.solve(scene, "dp5", rtol=1e-8).validity
    b = cn.solve(scene, "dp5", rtol=1e-6).validity
    assert a.basis == "energy bound" and a is b
    fast = scene.with_(impact_velocity=20.0)            # strains the recorder tracks (above 1e-2 a priori)
    with pytest.warns(cn.ContactValidityWarning, match="strain_bound"):    # the run says it left the bound
        tight = cn.solve(fast, "dp5", rtol=1e-8, strain_bound=1e-3).validity    # beyond the a priori bound
    assert tight.basis == "output samples" and tight.exceeds
    with pytest.warns(cn.ContactValidityWarning):
        assert cn.solve(fast, "dp5", rtol=1e-8, strain_bound=1e-3).validity is not tight
