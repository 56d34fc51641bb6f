"""The contact-law validity check of every solve: the strain δ/R* against the law's bound."""

import warnings

import numpy as np
import pytest

import chainode as cn
from chainode.contact_validity import ContactValidityWarning, contact_radii, energy_strain_bound


def _solve(scene, **kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        traj = cn.solve(scene, method=kw.pop("method", "dp5"), **kw)
    return traj, [x for x in w if issubclass(x.category, ContactValidityWarning)]


def test_reference_container_is_inside_by_its_energy_bound_and_is_not_tracked():
    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=2e-4, n_out=11, beads=[1, 28])
    traj, w = _solve(scene)
    assert traj.validity.basis == "energy bound" and not traj.validity.exceeds
    assert 1e-4 < traj.validity.strain < 1e-2  # about 3.5e-3 at the first small bead
    assert traj.max_overlap is None and not traj.stats.suspect and not w
    assert traj.stats.extra["strain_basis"] == "energy bound"


def test_an_impact_at_1000_m_s_is_flagged_from_unrecorded_contacts_too():
    scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=1e3, t_end=4e-5, n_out=9, beads=[1])
    traj, w = _solve(scene)
    v = traj.validity
    assert v.exceeds and v.basis == "output samples" and v.strain > 0.5 and v.limit == 0.1
    assert traj.stats.suspect and len(w) == 1
    assert "strain_bound=" in str(w[0].message) and v.contact in str(w[0].message)
    assert traj.stats.extra["max_strain"] == v.strain
    # a bound the user accepts: the same run is not flagged
    traj, w = _solve(scene, strain_bound=2.0)
    assert not traj.validity.exceeds and not traj.stats.suspect and not w


def test_sampled_strain_is_the_largest_recorded_overlap_over_the_reduced_radius():
    chain = cn.Chain.uniform(4, radius=2e-3, p=10.0, k=1e9)  # a contact too soft to stop the bead
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=1e-2, n_out=41, quantities=("displacement", "overlap"))
    traj, w = _solve(scene)
    rc, _, _ = contact_radii(chain)
    seen = np.nanmax(traj.overlap / rc[traj.contact - 1])
    assert traj.validity.strain == pytest.approx(seen, rel=1e-12)
    assert traj.validity.strain > 0.5 and traj.validity.exceeds and len(w) == 1
    # the same scene over a short window stays small: the check must not fire
    short = cn.Scene(chain, impact_velocity=0.1, t_end=4e-5, n_out=9)
    traj, w = _solve(short)
    assert traj.validity.basis == "output samples" and traj.validity.strain < 0.01
    assert not traj.validity.exceeds and not w and not traj.stats.suspect


def test_a_wall_contact_is_checked():
    chain = cn.Chain.uniform(3, radius=2e-3, right_wall=cn.Wall(k=1e6, p=1.5))
    scene = cn.Scene(chain, impact_velocity=5.0, t_end=1e-3, n_out=201)
    traj, w = _solve(scene)
    assert traj.validity.contact == "right wall" and traj.validity.exceeds and w


def test_strain_bound_none_switches_the_check_off_and_bad_values_fail_before_the_run():
    scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=1e3, t_end=4e-5, n_out=9)
    traj, w = _solve(scene, strain_bound=None)
    assert traj.validity.basis == "not checked" and not traj.stats.suspect and not w
    for bad in (-1.0, 0.0, float("nan"), "bogus"):
        with pytest.raises(cn.InputError, match="strain_bound"):
            cn.solve(scene, strain_bound=bad)


@pytest.mark.parametrize("method", ["RK45", "verlet"])
def test_other_methods_are_checked_the_same_way(method):
    scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=1e3, t_end=4e-5, n_out=9)
    traj, w = _solve(scene, method=method, rtol=1e-6)
    assert traj.validity.exceeds and w


def test_the_energy_bound_of_a_loose_contact_covers_the_gap():
    """A contact that starts open closes with all the energy: its bound is not lowered by the gap."""
    chain = cn.Chain.uniform(2, radius=2e-3, gap=[1e-4])
    scene = cn.Scene(chain, impact_velocity=0.5, t_end=4e-4, n_out=801, quantities=("overlap",))
    traj = cn.solve(scene, method="dp5", rtol=1e-10)
    rc, _, _ = contact_radii(chain)
    bound = energy_strain_bound(scene)[0][0] * rc[0]
    assert np.nanmax(traj.overlap) > 0  # the contact closed
    assert np.nanmax(traj.overlap) <= bound


def test_a_bound_below_what_the_recorder_tracks_is_reported_not_checked():
    """The container's strains are bounded by 3.5e-3 a priori, so its overlaps are not tracked."""
    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=1e-4, n_out=5, beads=[1])
    traj, w = _solve(scene, strain_bound=1e-3)
    assert traj.validity.basis == "not checked" and not traj.stats.suspect and not w
    assert "not checked" in str(traj.validity)


def test_the_command_line_names_the_validity_check_and_a_config_can_accept_larger_strains(tmp_path, capsys):
    from chainode.cli import main

    text = (
        '[chain]\nbuilder = "uniform"\nn_beads = 4\nradius = 2e-3\n'
        "[scene]\nimpact_velocity = 1000.0\nt_end = 4e-5\nn_out = 9\n"
        '[solver]\nmethod = "dp5"\n{extra}\n[output]\npath = "{path}"\noverwrite = true\n'
    )
    cfg = tmp_path / "run.toml"
    cfg.write_text(text.replace("{path}", (tmp_path / "run.nc").as_posix()).replace("{extra}", ""))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["run", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert "range of validity" in err and "strain" in err and "energy balance" not in err
    ds = cn.load_dataset(tmp_path / "run.nc")
    assert int(ds.suspect.values[0]) == 1 and "max_strain" in str(ds.solver_extra.values[0])
    cfg.write_text(text.replace("{path}", (tmp_path / "run.nc").as_posix()).replace("{extra}", "strain_bound = 2.0"))
    assert main(["run", str(cfg)]) == 0
    capsys.readouterr()
    cfg.write_text(text.replace("{path}", (tmp_path / "run.nc").as_posix()).replace("{extra}", "strain_bound = -1"))
    assert main(["run", str(cfg)]) == 1
    assert "strain_bound" in capsys.readouterr().err
