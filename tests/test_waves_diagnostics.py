"""Solitary-wave diagnostics, Nesterenko's wave, energy per section and across an interface."""

import math

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode import kernel
from chainode.energy_transfer import bead_energies, default_sections
from chainode.errors import InputError


@pytest.fixture(scope="module")
def uniform_run():
    scene = cn.Scene(cn.Chain.uniform(40, radius=4e-3), impact_velocity=0.2, t_end=5.5e-4, n_out=5)
    return cn.solve(scene, method="dp5", rtol=1e-10)


def test_nesterenko_wave_formulas():
    w = cn.nesterenko_wave(cn.Chain.uniform(10, radius=4e-3), 0.136)
    E, nu, rho = cn.STEEL.youngs_modulus, cn.STEEL.poisson_ratio, cn.STEEL.density
    assert w.sound_speed == pytest.approx(math.sqrt(2 * E / (math.pi * rho * (1 - nu**2))), rel=1e-12)
    assert w.speed == pytest.approx((16 / 25) ** 0.2 * w.sound_speed ** 0.8 * 0.136 ** 0.2, rel=1e-12)
    assert w.width / 8e-3 == pytest.approx(5 * math.pi / math.sqrt(10), rel=1e-12)
    assert w.velocity(0.0) == pytest.approx(0.136) and w.velocity(w.width) == 0.0
    assert w.velocity(w.fwhm / 2) == pytest.approx(0.068, rel=1e-12)
    # the long-wave relation between speed and strain, and V ∝ v_m^((p-1)/(p+1))
    assert w.speed == pytest.approx(w.sound_speed * math.sqrt(2 / 2.5) * w.strain ** 0.25, rel=1e-12)
    w2 = cn.nesterenko_wave(cn.Chain.uniform(10, radius=4e-3), 8 * 0.136)
    assert w2.speed / w.speed == pytest.approx(8 ** 0.2, rel=1e-12)
    with pytest.raises(InputError, match="^bead: beads 20 and 21 differ"):
        cn.nesterenko_wave(cn.Chain.container(), 0.1, bead=20)
    with pytest.raises(InputError, match="^peak_velocity"):
        cn.nesterenko_wave(cn.Chain.uniform(5), -1.0)


def test_measured_wave_is_slower_than_the_continuum_by_a_measured_fraction(uniform_run):
    d = cn.wave_diagnostics(uniform_run)
    assert d.attrs["stretch"] == "14-27"
    # a steady wave: equal peaks along the stretch, peak times on a straight line
    assert float(d.peak_velocity_spread) < 1e-3
    assert float(d.speed_stderr) < 1e-6 * float(d.speed)
    assert float(d.peak_velocity) / 0.2 == pytest.approx(0.68, abs=0.01)
    # the discrete chain runs slower than Nesterenko's formula at the same v_m (0.78 % measured)
    assert -0.012 < float(d.speed_difference) < -0.004
    # using v0 instead of v_m would overestimate the speed by ~8 %
    w0 = cn.nesterenko_wave(uniform_run.scene, 0.2)
    assert 0.06 < w0.speed / float(d.speed) - 1 < 0.10
    assert 1.0 < float(d.width_beads) < 2.5
    assert float(d.width) == pytest.approx(float(d.speed) * float(d.fwhm_time), rel=1e-12)


def test_speed_follows_the_force_to_the_one_sixth(uniform_run):
    runs = []
    for lam in (0.5, 4.0):
        scene = uniform_run.scene.with_(impact_velocity=0.2 * lam, t_end=5.5e-4 * lam ** -0.2)
        runs.append(cn.wave_diagnostics(cn.solve(scene, method="dp5", rtol=1e-10)))
    fit = cn.speed_force_law(runs)
    assert fit["exponent"] == pytest.approx(1 / 6, abs=1e-6)
    with pytest.raises(InputError, match="^diagnostics"):
        cn.speed_force_law(runs[:1])


def test_wave_diagnostics_rejects_a_stretch_the_wave_does_not_reach(uniform_run):
    with pytest.raises(InputError, match="^beads: the wave's peak passes fewer than 3"):
        cn.wave_diagnostics(uniform_run, beads=[36, 37, 38, 39])
    with pytest.raises(InputError, match="^beads: the stretch must hold beads of one radius"):
        cn.wave_diagnostics(cn.solve(cn.Scene(cn.Chain.container(2, 3, 2), impact_velocity=0.1, t_end=1e-5),
                                     method="dp5"), beads=[1, 2, 3])


def _container_run(n=(5, 10, 5), **kw):
    chain = cn.Chain.container(*n, **kw)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=4e-4, n_out=41)
    return cn.solve(scene, method="dp5", rtol=1e-10)


def test_bead_energies_sum_to_the_kernel_energy_also_when_loaded():
    for chain in (cn.Chain.container(3, 4, 3), cn.Chain.container(3, 4, 3, right_wall="same", static_force=2.0),
                  cn.Chain.uniform(6, left_wall="rigid", right_wall="rigid")):
        P = chain.kernel_params()
        y = np.random.default_rng(3).normal(0, 1e-7, 2 * chain.n_beads)
        K, U = bead_energies(y, P)
        assert K.sum() + U.sum() == pytest.approx(kernel.energy(y, P), rel=1e-10)
        assert U.min() >= -1e-25                                  # each part above the static state


def test_section_energy_is_a_sum_over_beads_and_partitions_the_chain():
    traj = _container_run()
    E = cn.section_energy(traj)
    assert E.section.values.tolist() == ["left", "middle", "right"]
    P = traj.scene.kernel_params()
    m = traj.scene.chain.mass
    j = 20
    x, v = traj.displacement[j], traj.velocity[j]
    # the middle section by hand: kinetic energy of beads 6..15, elastic energy of the contacts
    # inside it, and half of each of the two contacts that join it to its neighbours
    kin = 0.5 * np.sum(m[5:15] * v[5:15] ** 2)
    d = P.delta0 + x[:-1] - x[1:]
    U = P.k * np.maximum(d, 0) ** 2.5 / 2.5
    el = U[5:14].sum() + 0.5 * (U[4] + U[14])
    assert float(E.kinetic_energy.isel(time=j).sel(section="middle")) == pytest.approx(kin, rel=1e-12)
    assert float(E.elastic_energy.isel(time=j).sel(section="middle")) == pytest.approx(el, rel=1e-12)
    total = E.section_energy.sum("section")
    assert np.allclose(total, E.chain_energy, rtol=1e-12)
    assert np.allclose(E.momentum.sum("section"), traj.scene.chain.mass[0] * 0.2, rtol=1e-10)
    assert float(E.energy_fraction.isel(time=0).sel(section="left")) == 1.0


def test_section_energy_on_a_dataset_and_user_sections():
    traj = _container_run()
    ds = cn.to_dataset([traj, cn.solve(traj.scene.with_(impact_velocity=0.4), method="dp5", rtol=1e-10)])
    E = cn.section_energy(ds, sections={"first": (1, 7), "rest": (8, 20)})
    assert dict(E.sizes) == {"lam": 2, "time": 41, "section": 2}
    assert np.allclose(E.energy_fraction.sum("section"), 1.0, atol=1e-7)
    with pytest.raises(InputError, match="^sections: section 'x'"):
        cn.section_energy(traj, sections={"x": (3, 25)})
    partial = cn.solve(traj.scene.with_(beads=[1, 2]), method="dp5")
    with pytest.raises(InputError, match="every bead recorded"):
        cn.section_energy(partial)


def test_interface_transfer_is_a_sum_over_beads_and_conserves():
    traj = _container_run()
    tr = cn.interface_transfer(traj, 5)
    assert tr.attrs["end_bead"] == 15
    t = float(tr.passage_end)
    assert t == pytest.approx(float(cn.arrival_times(traj, beads=[15]).item()), rel=1e-14)
    Y = cn.states_at(traj, [t])[0]
    m = traj.scene.chain.mass
    P = traj.scene.kernel_params()
    x, v = Y[0::2], Y[1::2]
    d = P.delta0 + x[:-1] - x[1:]
    U = P.k * np.maximum(d, 0) ** 2.5 / 2.5
    e_right = 0.5 * np.sum(m[5:] * v[5:] ** 2) + U[5:].sum() + 0.5 * U[4]
    e0 = 0.5 * m[0] * 0.2 ** 2
    assert float(tr.energy_transmitted) == pytest.approx(e_right / e0, rel=1e-9)
    assert float(tr.energy_transmitted + tr.energy_reflected) == pytest.approx(1.0, abs=1e-8)
    assert float(tr.momentum_transmitted + tr.momentum_reflected) == pytest.approx(1.0, abs=1e-10)
    # heavy onto light: most of the energy goes through
    assert 0.5 < float(tr.energy_transmitted) < 1.0
    assert 0.0 < float(tr.momentum_transmitted) < 1.0
    # the same with the method's own states on any output grid
    again = cn.interface_transfer(cn.solve(traj.scene.with_(n_out=3), method="dp5", rtol=1e-10), 5)
    assert float(again.energy_transmitted) == float(tr.energy_transmitted)
    with pytest.raises(InputError, match="^contact"):
        cn.interface_transfer(traj, 20)


def test_trapped_energy_and_a_pulse_train():
    traj = _container_run()
    f = cn.trapped_energy(traj, "middle")
    E = cn.section_energy(traj)
    assert f == pytest.approx(float(E.energy_fraction.isel(time=-1).sel(section="middle")), rel=1e-9)
    assert 0 < f < 1
    pt = cn.pulse_train(traj, beads=(6, 15), min_fraction=1e-3)
    assert pt.attrs["count"] == pt.sizes["pulse"] >= 1
    assert float(pt.energy_fraction.sum()) == pytest.approx(1.0, rel=1e-12)
    K, U = bead_energies(cn.states_at(traj, [traj.scene.t_end])[0], traj.scene.kernel_params())
    lo, hi = int(pt.first_bead[0]), int(pt.last_bead[0])
    assert float(pt.energy[0]) == pytest.approx((K + U)[lo - 1:hi].sum(), rel=1e-12)
    assert default_sections(traj.scene) == {"left": (1, 5), "middle": (6, 15), "right": (16, 20)}
    with pytest.raises(InputError, match="^section: unknown section"):
        cn.trapped_energy(traj, "centre")


def test_the_embedded_sensor_force_is_the_mean_of_the_two_contact_forces(tmp_path):
    chain = cn.Chain.uniform(6, radius=4e-3, left_wall="rigid", right_wall="same", static_force=1.0)
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=4e-5, n_out=9,
                     quantities=("displacement", "velocity", "force", "sensor"))
    traj = cn.solve(scene, method="dp5", rtol=1e-10)
    f = traj.force                                             # contacts 1..5
    assert np.allclose(traj.sensor[:, 1:5], 0.5 * (f[:, :-1] + f[:, 1:]), rtol=1e-12)
    P = scene.kernel_params()
    x1 = traj.displacement[:, 0]
    f_wall = chain.left_wall.k * np.maximum(P.wall_delta0[0] - x1, 0) ** 1.5
    assert np.allclose(traj.sensor[:, 0], 0.5 * (f_wall + f[:, 0]), rtol=1e-9)
    assert traj.sensor[0, 3] == pytest.approx(1.0, rel=1e-9)         # at rest: the static force
    free = cn.solve(cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=2e-5, n_out=5,
                             quantities=("velocity", "force", "sensor")), method="dp5")
    assert np.allclose(free.sensor[:, 0], 0.5 * free.force[:, 0], rtol=1e-9, atol=1e-12)
    path = tmp_path / "sensor.nc"
    cn.save_dataset(cn.to_dataset(traj), path)
    back = cn.load_dataset(path)
    assert back.sensor.attrs["units"] == "N"
    assert np.array_equal(back.sensor.isel(lam=0).values, traj.sensor)
    assert np.array_equal(traj.bead_series(2, "sensor"), traj.sensor[:, 1])


def test_chainode_waves_prints_and_writes_the_report(tmp_path, capsys):
    from chainode.cli import main

    scene = cn.Scene(cn.Chain.container(4, 8, 4), impact_velocity=0.2, t_end=2.5e-4, n_out=11)
    path = tmp_path / "run.nc"
    cn.save_dataset(cn.to_dataset(cn.solve(scene, method="dp5", rtol=1e-9)), path)
    out = tmp_path / "waves.nc"
    assert main(["waves", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "interface 4/5: energy transmitted" in text and "energy at t_end: left" in text
    rep = xr.open_dataset(out)
    assert float(rep.interface_energy_transmitted.sel(interface=4).item()) + \
        float(rep.interface_energy_reflected.sel(interface=4).item()) == pytest.approx(1.0, abs=1e-7)
    assert rep.arrival_time.attrs["units"] == "s"
    assert main(["waves", str(path), "--lam", "3"]) == 1
    assert "--lam: no run at lam = 3" in capsys.readouterr().err


def test_chainode_waves_says_a_bead_was_not_reached_instead_of_nan(tmp_path, capsys):
    from chainode.cli import main

    scene = cn.Scene(cn.Chain.container(4, 8, 4), impact_velocity=0.2, t_end=2e-5, n_out=11)  # before bead 16
    path = tmp_path / "short.nc"
    cn.save_dataset(cn.to_dataset(cn.solve(scene, method="dp5", rtol=1e-9)), path)
    assert main(["waves", str(path)]) == 0
    text = capsys.readouterr().out
    assert "bead    16: not reached by the end of the run" in text and "nan" not in text
