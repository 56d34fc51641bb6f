"""Dissipative laws, gaps and background damping from the parameter language, TOML files, sweeps and the CLI."""

import re

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode.cli import main
from chainode.params import contact_types, resolve_params, scene_from_params
from chainode.run_config import RunConfig, load_run_config

RUN = """\
[chain]
builder = "container"
n_left = 3
n_middle = 4
n_right = 3
right_wall = "same"
law = {name = "viscoelastic", damping_time = 1e-7}
{extra}

[chain.contact_laws]
large-small = {name = "dashpot", c = 2.0}
wall = "hunt_crossley"

[scene]
t_end = 2e-4
n_out = 21

[solver]
method = "dp5"
rtol = 1e-9

[output]
path = "{path}"
"""


def _config(tmp_path, extra="background_damping = 0.01", laws=None):
    text = RUN.replace("{extra}", extra).replace("{path}", (tmp_path / "run.nc").as_posix())
    if laws is not None:
        text = text.replace('large-small = {name = "dashpot", c = 2.0}', laws)
    cfg = tmp_path / "run.toml"
    cfg.write_text(text)
    return cfg


def test_a_law_table_per_contact_type_from_toml(tmp_path, capsys):
    cfg = load_run_config(_config(tmp_path))
    chain = cfg.scene().chain
    names = [law.name for law in chain.law]
    assert names == [
        "viscoelastic",
        "viscoelastic",
        "dashpot",
        "viscoelastic",
        "viscoelastic",
        "viscoelastic",
        "dashpot",
        "viscoelastic",
        "viscoelastic",
    ]
    assert chain.law[2] == cn.Dashpot(c=2.0) and chain.right_wall.law == cn.HuntCrossley()
    assert chain.background_damping.tolist() == [0.01] * 10
    assert main(["run", str(_config(tmp_path))]) == 0
    assert "dissipated by t_end" in capsys.readouterr().out
    ds = cn.load_dataset(tmp_path / "run.nc")
    assert float(ds.dissipated.isel(lam=0, time=-1)) > 0
    assert ds.chain_background_damping.attrs["units"] == "kg s-1"
    assert float(ds.energy_error.item()) < 1e-6
    # the file gives back the scene it was run from
    back = cn.Scene.from_dict(cn.encoding.read_scene_record(ds)["scenes"][0])
    assert [law.name for law in back.chain.law] == names and back.chain.background_damping.tolist() == [0.01] * 10


def test_contact_types_and_gaps_from_parameters():
    q = resolve_params({"n_left": 2, "n_middle": 3, "n_right": 1})
    assert contact_types(q) == ["large-large", "large-small", "small-small", "small-small", "large-small"]
    assert contact_types(resolve_params({"chain": "uniform", "n_beads": 3})) == ["bead-bead"] * 2
    s = scene_from_params(
        {
            "chain": "uniform",
            "n_beads": 4,
            "gap": 1e-7,
            "background_damping": 0.5,
            "contact_laws": {"bead-bead": "dashpot"},
        }
    )
    assert s.chain.gap.tolist() == [1e-7] * 3 and s.chain.law == cn.Dashpot()
    # one value per contact (gap) and per bead (background damping), as lists
    s = scene_from_params({"chain": "uniform", "n_beads": 4, "gap": [0.0, 1e-7, 0.0],
                           "background_damping": [0.0, 0.1, 0.2, 0.3]})
    assert s.chain.gap.tolist() == [0.0, 1e-7, 0.0] and s.chain.background_damping.tolist() == [0.0, 0.1, 0.2, 0.3]
    with pytest.raises(cn.InputError, match=r"^chain\.gap: expected 3 values, got 2"):
        RunConfig(params={"chain": "uniform", "n_beads": 4, "gap": [0.0, 1e-7]}).scene()
    with pytest.raises(cn.InputError, match=r"^chain\.background_damping\[1\]: must be >= 0"):
        RunConfig(params={"background_damping": [0.0, -0.1]})


BAD_TOML = [
    ("background_damping = -1.0", None, "chain.background_damping: must be >= 0"),
    (
        "gap = 1e-7\nstatic_force = 1.0",
        None,
        "chain.gap: a contact cannot be open (a gap) and preloaded (chain.static_force)",
    ),
    ("gap = 1e-7\nl0 = 1e-8", None, "chain.gap: a contact cannot be open (a gap) and preloaded (chain.l0)"),
    ("gap = -1e-7", None, "chain.gap: must be >= 0"),
    ("", 'large-small = {name = "viscous", c = 2.0}', "chain.contact_laws.large-small: unknown contact law 'viscous'"),
    (
        "",
        'large-small = {name = "dashpot", c = -2.0}',
        "chain.contact_laws.large-small.c: a damping constant must be >= 0",
    ),
    ("", 'medium-small = "power"', "chain.contact_laws.medium-small: not a contact type of chain = 'container'"),
    (
        "",
        'large-small = {name = "dashpot", gamma = 2.0}',
        "chain.contact_laws.large-small: the 'dashpot' law has no constant(s) ['gamma']",
    ),
]


@pytest.mark.parametrize("extra, laws, named", BAD_TOML)
def test_bad_dissipation_parameters_in_toml_name_the_key(tmp_path, capsys, extra, laws, named):
    path = _config(tmp_path, extra, laws)
    with pytest.raises(cn.InputError, match="^" + re.escape(named)):
        load_run_config(path)
    assert main(["run", str(path)]) == 1  # the command line says the same, nothing written
    assert capsys.readouterr().err.startswith(f"chainode: error: {named}")
    assert not (tmp_path / "run.nc").exists()


@pytest.mark.parametrize(
    "params, named",
    [
        ({"law": {"name": "viscoelastic", "damping_time": -1e-7}}, "chain.law.damping_time: a damping constant"),
        ({"law": "viscous"}, "chain.law: unknown contact law 'viscous'"),
        (
            {"chain": "uniform", "contact_laws": {"large-small": "power"}},
            "chain.contact_laws.large-small: not a contact type of chain = 'uniform'",
        ),
        ({"contact_laws": "dashpot"}, "chain.contact_laws: expected a table"),
    ],
)
def test_bad_laws_from_python_name_the_parameter(params, named):
    with pytest.raises(cn.InputError, match="^" + named):
        RunConfig(params={("chain" if k == "builder" else k): v for k, v in params.items()})


def test_container_command_takes_laws_damping_and_gaps(capsys):
    args = ["container", "--t-end", "3e-4", "--n-out", "31", "--rtol", "1e-9"]
    assert (
        main(
            args
            + ["--law", '{name = "viscoelastic", damping_time = 1e-7}', "--background-damping", "0.01", "--gap=1e-8"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "dissipated" in out and "energy balance" in out
    frac = float(out.split("dissipated")[1].split()[0])
    assert 0.0 < frac < 1.0
    for bad, named in (
        (["--law", "viscous"], "--law: unknown contact law 'viscous'"),
        (["--law", "{name = 'dashpot'"], "--law: not an inline TOML table"),
        (["--law", '{name = "dashpot", c = -1}'], "--law.c: a damping constant must be >= 0"),
        (["--background-damping", "-1"], "--background-damping: must be >= 0"),
        (["--gap=-1e-7"], "--gap: "),
    ):
        assert main(args + bad) == 1
        assert capsys.readouterr().err.startswith(f"chainode: error: {named}"), bad


def test_a_sweep_over_background_damping(tmp_path):
    cfg = {
        "base": {
            "chain": "uniform",
            "n_beads": 6,
            "t_end": 1e-4,
            "n_out": 11,
            "gap": 1e-8,
            "law": {"name": "viscoelastic", "damping_time": 1e-7},
            "contact_laws": {"wall": {"name": "dashpot", "c": 1.0}},
            "right_wall": "same",
        },
        "grid": {"background_damping": [0.0, 0.2]},
    }
    cn.sweep(cfg, tmp_path / "res", workers=1, progress=False)
    ds = cn.open_sweep(tmp_path / "res")
    lost = ds.dissipated.isel(time=-1).values.ravel() / ds.energy.isel(time=0).values.ravel()
    assert lost[1] > lost[0] > 0  # background damping adds to the contacts' loss
    assert np.all(ds.energy_error.values < 1e-6)


def test_per_contact_laws_are_variables_on_the_contact(tmp_path):
    """One law per contact: its name and constants are per-contact variables (units from the laws), not JSON."""
    laws = [cn.ViscoelasticHertz(damping_time=1e-7)] * 3 + [cn.Dashpot(c=2.0)] * 2 + [cn.PowerLaw()]
    chain = cn.Chain.uniform(7, law=laws, right_wall="same", background_damping=0.01)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=5e-5, n_out=5)
    ds = cn.to_dataset([cn.solve(scene, method="dp5", rtol=1e-8)])
    assert ds.contact_law.values.tolist() == ["viscoelastic"] * 3 + ["dashpot"] * 2 + ["power"]
    assert ds.contact_law_damping_time.attrs["units"] == "s" and ds.contact_law_c.attrs["units"] == "N s m-1"
    np.testing.assert_array_equal(ds.contact_law_c.values, [np.nan] * 3 + [2.0, 2.0, np.nan])
    assert "viscoelastic" not in ds.attrs["scenes_json"]
    cn.save_dataset(ds, tmp_path / "laws.nc")
    back = cn.load_dataset(tmp_path / "laws.nc")
    xr.testing.assert_identical(ds, back)
    cn.validate_dataset(tmp_path / "laws.nc")
    again = cn.Scene.from_dict(cn.encoding.read_scene_record(back)["scenes"][0])
    assert again.chain.law == chain.law and again.chain.right_wall.law == chain.right_wall.law
