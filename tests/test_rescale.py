"""cn.rescale: a run at λ predicted from a run at 1 by exact rescaling, for trajectories and datasets."""

import numpy as np
import pytest
import xarray as xr

import chainode as cn


@pytest.fixture(scope="module")
def pair():
    scene = cn.Scene(cn.Chain.uniform(8, radius=2e-3), impact_velocity=0.1, t_end=8e-5, n_out=81,
                     quantities=("displacement", "velocity", "force", "overlap", "energy"))
    one = cn.solve(scene, method="DOP853", rtol=1e-12)
    return scene, one


def test_rescaled_trajectory_is_the_direct_solve(pair):
    scene, one = pair
    six = cn.rescale(one, 6.0)
    direct = cn.solve(six.scene, method="DOP853", rtol=1e-12)
    np.testing.assert_allclose(six.time, direct.time, rtol=1e-15)
    for name in ("displacement", "velocity", "force", "overlap"):
        a, b = getattr(six, name), getattr(direct, name)
        assert np.abs(a - b).max() < 1e-8 * np.abs(b).max(), name
    assert six.scene.impact_velocity == pytest.approx(0.6) and six.stats.extra["rescaled_by"] == 6.0
    assert six.stats.nrhs == 0 and "rescaled by lam = 6" in six.stats.message
    assert six.energy_error == pytest.approx(one.energy_error, rel=1e-6)
    back = cn.rescale(six, 1 / 6.0)                                # and back, to roundoff
    np.testing.assert_allclose(back.displacement, one.displacement, rtol=1e-13, atol=1e-25)
    np.testing.assert_allclose(back.time, one.time, rtol=1e-13)


def test_rescale_maps_a_loaded_chain_onto_the_scaled_precompression():
    chain = cn.Chain.uniform(6, right_wall="same", static_force=0.5)
    one = cn.solve(cn.Scene(chain, impact_velocity=0.05, t_end=6e-5, n_out=31), method="DOP853", rtol=1e-12)
    two = cn.rescale(one, 2.0)
    assert two.scene.chain.static_force == pytest.approx(0.5 * 2.0 ** 1.2)
    np.testing.assert_allclose(two.scene.chain.delta0, chain.delta0 * 2.0 ** 0.8, rtol=1e-12)
    direct = cn.solve(two.scene, method="DOP853", rtol=1e-12)
    assert np.abs(two.displacement - direct.displacement).max() < 1e-8 * np.abs(direct.displacement).max()


def test_rescaled_dataset_is_a_valid_dataset_of_the_predicted_runs(pair, tmp_path):
    scene, one = pair
    two = cn.solve(scene.with_(impact_velocity=0.2), method="DOP853", rtol=1e-12)
    ds = cn.to_dataset([one, two], lam=[1.0, 2.0])
    r = cn.rescale(ds, 4.0)
    assert r.lam.values.tolist() == [4.0, 8.0] and r.attrs["rescaled_by"] == 4.0
    cn.validate_dataset(r)
    want = cn.to_dataset([cn.rescale(one, 4.0), cn.rescale(two, 4.0)], lam=[4.0, 8.0])
    np.testing.assert_allclose(r.displacement, want.displacement, rtol=1e-14)
    np.testing.assert_allclose(r.time_phys, want.time_phys, rtol=1e-14)
    np.testing.assert_allclose(r.impact_velocity, [0.4, 0.8])
    assert cn.scene_from_dataset(r, 8.0).impact_velocity == pytest.approx(0.8)
    path = cn.save_dataset(r, tmp_path / "r.nc")
    xr.testing.assert_identical(cn.load_dataset(path), r)
    np.testing.assert_allclose(cn.rescale(r, 0.25).displacement, ds.displacement, rtol=1e-13, atol=1e-25)


def test_rescale_names_its_bad_arguments(pair):
    _, one = pair
    with pytest.raises(cn.InputError, match="^run"):
        cn.rescale("a file name", 2.0)
    with pytest.raises(cn.InputError, match="^lam"):
        cn.rescale(one, -1.0)
    mixed = cn.Scene(cn.Chain.from_beads([2e-3] * 3, p=[1.5, 2.0], k=1e10), impact_velocity=0.1, t_end=1e-5)
    with pytest.raises(cn.InputError, match="^chain: self-similarity needs one contact exponent"):
        cn.rescale(cn.solve(mixed, method="DOP853"), 2.0)


def test_rescale_of_a_damped_chain_scales_its_damping_and_dissipated_work():
    """A damping law keeps the scaling only with its constant scaled: rescale predicts that run."""
    law = cn.ViscoelasticHertz(damping_time=2e-6)
    scene = cn.Scene(cn.Chain.uniform(5, radius=2e-3, law=law, background_damping=0.01), impact_velocity=0.1,
                     t_end=5e-5, n_out=11)
    one = cn.solve(scene, method="dp5", rtol=1e-11)
    four = cn.rescale(one, 4.0)
    sigma = law.scaling_exponent(1.5)
    assert four.scene.chain.law.damping_time == pytest.approx(2e-6 * 4.0**sigma, rel=1e-14)
    assert four.scene.chain.background_damping[0] == pytest.approx(0.01 * 4.0**0.2, rel=1e-14)
    direct = cn.solve(four.scene, method="dp5", rtol=1e-11)
    scale = abs(direct.displacement).max()
    assert abs(four.displacement - direct.displacement).max() < 1e-8 * scale
    assert float(one.dissipated[-1]) > 1e-3 * float(one.energy[0])       # the damping matters here
    np.testing.assert_allclose(four.dissipated, direct.dissipated, rtol=1e-6, atol=1e-9 * float(direct.energy[0]))
