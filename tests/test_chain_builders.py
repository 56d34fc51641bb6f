"""Chain builders of the literature: the beads they make, their errors, and the picture of a chain."""

import numpy as np
import pytest

import chainode as cn


def test_tapered_forward_and_backward_are_mirror_images():
    f = cn.tapered_chain(8, radius=4e-3, taper=0.1)
    np.testing.assert_allclose(f.radius, 4e-3 * 0.9 ** np.arange(8), rtol=1e-15)
    b = cn.tapered_chain(8, radius=4e-3, taper=0.1, direction="backward")
    np.testing.assert_array_equal(b.radius, f.radius[::-1])
    np.testing.assert_allclose(f.mass[1:] / f.mass[:-1], 0.9**3, rtol=1e-12)
    # Hertz constants of unequal spheres, as from_beads computes them
    assert f.k[0] == pytest.approx(cn.hertz_constant(f.radius[0], f.radius[1], cn.STEEL), rel=1e-14)
    assert np.array_equal(cn.tapered_chain(5, taper=0.0).radius, cn.Chain.uniform(5).radius)


def test_dimer_decorated_impurity_layouts():
    glass = cn.Material(youngs_modulus=63e9, poisson_ratio=0.23, density=2500.0, name="glass")
    d = cn.dimer_chain(3, 3e-3, 3e-3, material_b=glass, odd=True)
    assert d.n_beads == 7 and [m.name for m in d.materials[:3]] == ["steel", "glass", "steel"]
    assert d.mass[0] / d.mass[1] == pytest.approx(7800 / 2500)
    c = cn.decorated_chain(3, 4e-3, 1e-3, n_small=2, closed=False)
    assert (c.radius * 1e3).tolist() == [4, 1, 1] * 3
    i = cn.impurity_chain(10, 4e-3, impurities={3: 2e-3, 7: (4e-3, glass)}, right_wall="rigid")
    assert i.radius[2] == 2e-3 and i.materials[6] is glass and i.right_wall.kind == "rigid"


def test_random_chain_is_reproducible_from_its_seed():
    a = cn.random_chain(50, 2e-3, 0.3, seed=7)
    assert np.array_equal(a.radius, cn.random_chain(50, 2e-3, 0.3, seed=7).radius)
    assert not np.array_equal(a.radius, cn.random_chain(50, 2e-3, 0.3, seed=8).radius)
    assert np.all(np.abs(a.radius / 2e-3 - 1) <= 0.3) and a.radius.std() > 0.05 * 2e-3
    ln = cn.random_chain(2000, 2e-3, 0.1, seed=1, distribution="lognormal")
    assert np.log(ln.radius / 2e-3).std() == pytest.approx(0.1, rel=0.1)


@pytest.mark.parametrize("call, name", [
    (lambda: cn.tapered_chain(5, taper=1.0), "taper"),
    (lambda: cn.tapered_chain(5, direction="sideways"), "direction"),
    (lambda: cn.tapered_chain(0), "n_beads"),
    (lambda: cn.dimer_chain(2, radius_b=-1.0), "radius_b"),
    (lambda: cn.decorated_chain(2, n_small=0), "n_small"),
    (lambda: cn.impurity_chain(5, impurities=[6]), "impurities"),
    (lambda: cn.impurity_chain(5, impurities=[2, 2]), "impurities"),
    (lambda: cn.random_chain(5, seed=-1), "seed"),
    (lambda: cn.random_chain(5, spread=1.5, seed=1), "spread"),
    (lambda: cn.random_chain(5, seed=1, distribution="normal"), "distribution"),
])
def test_bad_builder_input_names_the_argument(call, name):
    with pytest.raises(cn.InputError, match=f"^{name}"):
        call()


def test_plot_chain_draws_every_bead_to_scale(tmp_path):
    import matplotlib.pyplot as plt

    chain = cn.impurity_chain(9, impurities=[5], impurity_radius=2e-3, right_wall="same")
    fig = cn.plot_chain(chain, tmp_path / "chain.png")
    from matplotlib.patches import Circle, Rectangle

    ax = fig.axes[0]
    beads = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(beads) == 9 and sum(isinstance(p, Rectangle) for p in ax.get_children()) >= 1   # the wall
    radii = sorted(round(p.radius, 9) for p in beads)
    assert radii == sorted(round(r * 1e3, 9) for r in chain.radius)
    centres = [p.center[0] for p in beads]
    assert np.allclose(np.diff(centres), (chain.radius[:-1] + chain.radius[1:]) * 1e3)   # beads touch
    assert (tmp_path / "chain.png").stat().st_size > 1000
    plt.close(fig)
    with pytest.raises(cn.InputError, match="^chain"):
        cn.plot_chain("not a chain")


# ----------------------------------------------------------------------------- in configuration files
GLASS = {"youngs_modulus": 63e9, "poisson_ratio": 0.23, "density": 2500.0, "name": "glass"}


@pytest.mark.parametrize(
    "params, chain",
    [
        ({"chain": "tapered", "n_beads": 6, "taper": 0.1, "direction": "backward"},
         lambda: cn.tapered_chain(6, taper=0.1, direction="backward")),
        ({"chain": "dimer", "n_pairs": 3, "radius_a": 3e-3, "radius_b": 3e-3, "material_b": GLASS, "odd": True},
         lambda: cn.dimer_chain(3, 3e-3, 3e-3, material_b=cn.Material(**GLASS), odd=True)),
        ({"chain": "decorated", "n_cells": 3, "radius_small": 1e-3, "n_small": 2, "closed": False},
         lambda: cn.decorated_chain(3, 4e-3, 1e-3, n_small=2, closed=False)),
        ({"chain": "impurity", "n_beads": 8, "impurities": [3, 6], "impurity_radius": 2e-3,
          "impurity_material": GLASS, "right_wall": "rigid"},
         lambda: cn.impurity_chain(8, impurities=[3, 6], impurity_radius=2e-3,
                                   impurity_material=cn.Material(**GLASS), right_wall="rigid")),
        ({"chain": "random", "n_beads": 7, "spread": 0.3, "seed": 11, "distribution": "lognormal"},
         lambda: cn.random_chain(7, spread=0.3, seed=11, distribution="lognormal")),
    ],
)
def test_a_config_names_the_chains_of_the_literature(params, chain):
    from chainode.params import scene_from_params

    built, want = scene_from_params(params).chain, chain()
    np.testing.assert_array_equal(built.radius, want.radius)
    np.testing.assert_array_equal(built.mass, want.mass)
    np.testing.assert_array_equal(built.k, want.k)
    assert (built.right_wall is None) == (want.right_wall is None)


def test_chain_builders_run_from_toml_and_sweep(tmp_path):
    from chainode.cli import main

    cfg = tmp_path / "run.toml"
    cfg.write_text('[chain]\nbuilder = "random"\nn_beads = 6\nradius = 2e-3\nspread = 0.2\nseed = 4\n'
                   '[scene]\nimpact_velocity = 0.1\nt_end = 4e-5\nn_out = 9\n[solver]\nmethod = "dp5"\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "r.nc")]) == 0
    ds = cn.load_dataset(tmp_path / "r.nc")
    np.testing.assert_array_equal(ds.radius.values, cn.random_chain(6, radius=2e-3, spread=0.2, seed=4).radius)
    assert float(ds.energy_error.max()) < 1e-6            # a physical run: energy kept
    # a sweep over the taper ratio: the beads change from point to point, recorded per point
    spec = cn.SweepSpec(base={"chain": "tapered", "n_beads": 5, "radius": 2e-3, "t_end": 3e-5, "n_out": 5},
                        grid={"taper": [0.0, 0.2]})
    cn.sweep(spec, tmp_path / "s", workers=1, progress=False)
    sw = cn.open_sweep(tmp_path / "s")
    assert sw.radius.dims == ("point", "bead")
    np.testing.assert_allclose(sw.radius.isel(point=1), 2e-3 * 0.8 ** np.arange(5), rtol=1e-15)
    assert (sw.rescaled_from == -1).all()                 # two chains: no point is an image of the other


@pytest.mark.parametrize(
    "toml, name",
    [
        ('[chain]\nbuilder = "random"\n', "chain.seed"),                     # a random chain needs its seed
        ('[chain]\nbuilder = "tapered"\ntaper = 1.2\n', "chain.taper"),
        ('[chain]\nbuilder = "tapered"\ndirection = "up"\n', "chain.direction"),
        ('[chain]\nbuilder = "dimer"\ntaper = 0.1\n', "chain.taper"),       # applies to another chain
        ('[chain]\nbuilder = "dimer"\nmaterial_b = "glass"\n', "chain.material_b"),
        ('[chain]\nbuilder = "impurity"\nn_beads = 5\nimpurities = [9]\n', "chain.impurities"),
        ('[chain]\nbuilder = "random"\nseed = 1\ndistribution = "normal"\n', "chain.distribution"),
        ('[chain]\nbuilder = "spiral"\n', "chain.builder"),
    ],
)
def test_bad_chain_keys_in_a_config_are_named(tmp_path, toml, name):
    from chainode.run_config import load_run_config

    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    with pytest.raises(cn.InputError, match=rf"^{name}: "):
        load_run_config(cfg).scene()
