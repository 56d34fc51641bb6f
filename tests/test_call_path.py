"""The Python side of a solve: what a scene computes once, and what the recorder copies."""

import math
import pickle
import warnings

import numpy as np
import pytest

import chainode as cn
from chainode import contacts
from chainode.contact_validity import energy_strain_bound, energy_strain_max, scene_strain_limits, strain_limits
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
    for bad in ("max", "max", True, True, -1.0, [0.1]):
        with pytest.raises(InputError, match="strain_bound"):
            scene_strain_limits(scene, bad)
        with pytest.raises(InputError, match="strain_bound"):
            cn.solve(scene, "dp5", strain_bound=bad)


def test_energy_strain_max_is_kept_only_for_the_scenes_own_arrays():
    from chainode import kernel

    scene = _scene()
    s, sl, sr = energy_strain_bound(scene)
    assert energy_strain_max(scene) == np.max(s) and math.isnan(sl) and math.isnan(sr)
    assert "energy_strain_max" in scene._memo
    general = kernel.generalise(scene.kernel_params())
    assert energy_strain_max(scene, general) == pytest.approx(energy_strain_max(scene), rel=1e-14)
    np.testing.assert_allclose(energy_strain_bound(scene, general)[0], s, rtol=1e-14)
    walled = cn.Scene(cn.Chain.uniform(5, left_wall="rigid"), impact_velocity=0.2, t_end=4e-5, n_out=5)
    s, sl, sr = energy_strain_bound(walled)
    assert energy_strain_max(walled) == max(np.max(s), sl)


def _memo_arrays(scene):
    """Bytes of the numpy arrays the scene's memo holds, its kernel arrays left out."""
    seen = []

    def walk(v):
        if isinstance(v, np.ndarray):
            seen.append(v.nbytes)
        elif isinstance(v, (tuple, list)):
            for u in v:
                walk(u)
        elif hasattr(v, "__dict__"):
            walk(list(vars(v).values()))

    for k, v in scene._memo.items():
        if k != "kernel_params":
            walk(v)
    return sum(seen)


@pytest.mark.parametrize("fast", [False, True])
def test_a_solve_keeps_no_per_contact_array_on_the_scene(fast):
    """What a solve keeps for its checks is a few numbers, whatever the chain's length (the a priori
    validity, the largest a priori strain, the initial energy and scales): nothing per contact."""
    for m in (20, 2000):
        chain = cn.Chain.uniform(m, left_wall="rigid")
        scene = cn.Scene(chain, impact_velocity=20.0 if fast else 0.2, t_end=2e-6, n_out=3, beads=[1])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tr = cn.solve(scene, "dp5", rtol=1e-6, strain_bound=1e-3 if fast else "law")
        assert tr.validity.basis == ("output samples" if fast else "energy bound")
        assert _memo_arrays(scene) <= 64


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


def test_per_contact_values_taken_in_blocks_are_the_whole_chains(monkeypatch):
    """Static overlaps, kernel tables, overlap bounds and the validity checks computed a few contacts at a
    time (blocks of 3, mixed laws, walls, gaps, preload) are those computed in one piece, bit for bit."""
    from chainode import chain as chain_module
    from chainode import contact_validity as cv

    visco = cn.ViscoelasticHertz(damping_time=2e-8)
    chains = [cn.Chain.container(4, 6, 4, left_wall="rigid", right_wall="same", static_force=1.0),
              cn.Chain.uniform(11, gap=np.linspace(0.0, 1e-7, 10)),
              cn.Chain.uniform(11, law=[visco if c % 3 else cn.PowerLaw() for c in range(10)], right_wall="rigid")]
    for ch in chains:
        scene = cn.Scene(ch, impact_velocity=0.2, t_end=4e-5, n_out=5)
        e = scene.initial_energy()
        one = (ch.delta0, ch.kernel_params(), ch.overlap_bounds(e), cv.energy_strain_bound(scene),
               cv._a_priori(scene, 1.0, 1.0), cv._a_priori(scene, "law", None), cv.energy_strain_max(scene))
        monkeypatch.setattr(chain_module, "CONTACT_BLOCK", 3)
        fresh = cn.Scene(ch, impact_velocity=0.2, t_end=4e-5, n_out=5)
        blocks = (ch.delta0, ch.kernel_params(), ch.overlap_bounds(e), cv.energy_strain_bound(fresh),
                  cv._a_priori(fresh, 1.0, 1.0), cv._a_priori(fresh, "law", None), cv.energy_strain_max(fresh))
        monkeypatch.undo()
        np.testing.assert_array_equal(one[0], blocks[0])
        for name in ("inv_mass", "delta0", "law", "par", "wall", "wall_delta0", "external", "drag"):
            np.testing.assert_array_equal(getattr(one[1], name), getattr(blocks[1], name))
        assert one[1].kinds == blocks[1].kinds and one[1].spec == blocks[1].spec
        np.testing.assert_array_equal(one[2][0], blocks[2][0])
        assert one[2][1:] == blocks[2][1:]
        np.testing.assert_array_equal(one[3][0], blocks[3][0])
        assert one[4] is not None and one[4:] == blocks[4:]
        np.testing.assert_array_equal(ch.overlap_bounds(e, 2, 7)[0], one[2][0][2:7])
        with pytest.raises(InputError, match="start, stop"):
            ch.overlap_bounds(e, 5, 2)


def test_the_default_verlet_step_taken_in_blocks_is_the_whole_chains(monkeypatch):
    from chainode import chain as chain_module
    from chainode import kernel
    from chainode.solvers import compiled

    for ch in (cn.Chain.container(left_wall="rigid", right_wall="same"), cn.Chain.uniform(2, right_wall="rigid"),
               cn.Chain.uniform(9, static_force=2.0)):
        scene = cn.Scene(ch, impact_velocity=0.2, t_end=4e-5, n_out=5)
        d, dl, dr = ch.overlap_bounds(scene.initial_energy())
        whole = compiled.VERLET_SAFETY * 2.0 / math.sqrt(kernel.frequency_bound_sq_at(d, dl, dr, scene.kernel_params()))
        assert compiled.default_verlet_step(scene) == whole
        monkeypatch.setattr(chain_module, "CONTACT_BLOCK", 3)
        assert compiled.default_verlet_step(scene) == whole
        monkeypatch.undo()
