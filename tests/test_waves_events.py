"""Event-located times against closed forms, a fine-grid search and the output grid."""

import math

import numpy as np
import pytest

import chainode as cn
from chainode.errors import InputError
from chainode.events import CONTACT_TOL, locate_events, states_at


def _pair(v=0.2):
    ch = cn.Chain.uniform(2, radius=4e-3)
    c = cn.two_body_collision(ch.mass[0], ch.mass[1], ch.k[0], ch.p[0], v)
    return ch, c


@pytest.mark.parametrize("method", ["dp5", "DOP853", "cvode-adams", "LSODA"])
def test_two_body_contact_time_and_peak_overlap_match_the_closed_form(method):
    ch, c = _pair()
    scene = cn.Scene(ch, impact_velocity=0.2, t_end=1.5 * c["contact_time"], n_out=5)
    ev = locate_events(cn.solve(scene, method=method, rtol=1e-12))
    tc, dm = c["contact_time"], c["delta_max"]
    assert abs(ev.opening_time.item() / tc - 1) < 1e-9
    assert abs(ev.peak_force_time.item() / (0.5 * tc) - 1) < 1e-8
    assert abs(ev.peak_overlap.item() / dm - 1) < 1e-9
    assert abs(ev.peak_force.item() / (ch.k[0] * dm ** 1.5) - 1) < 1e-9
    # closing: the overlap reaches CONTACT_TOL of the scale within that fraction of t_c
    assert 0 < ev.closing_time.item() < 10 * CONTACT_TOL * tc
    # bead 2 leaves with the elastic velocity (equal masses: all of it) when the contact opens
    assert abs(ev.peak_velocity.sel(bead=2).item() / c["v2_out"] - 1) < 1e-9
    assert abs(ev.peak_velocity_time.sel(bead=2).item() / tc - 1) < 1e-8
    assert ev.peak_velocity_time.sel(bead=1).item() == 0.0          # the impact itself


def test_two_body_general_exponent_and_unequal_masses():
    ch = cn.Chain(radius=[4e-3, 3e-3], mass=[2e-3, 0.7e-3], k=[3e11], p=2.5)
    c = cn.two_body_collision(ch.mass[0], ch.mass[1], ch.k[0], ch.p[0], 0.3)
    scene = cn.Scene(ch, impact_velocity=0.3, t_end=1.3 * c["contact_time"], n_out=3)
    ev = locate_events(cn.solve(scene, method="dp5", rtol=1e-12))
    assert abs(ev.opening_time.item() / c["contact_time"] - 1) < 1e-9
    assert abs(ev.peak_overlap.item() / c["delta_max"] - 1) < 1e-9
    assert abs(ev.peak_velocity.sel(bead=2).item() / c["v2_out"] - 1) < 1e-9


def test_verlet_events_are_right_to_its_own_order():
    ch, c = _pair()
    scene = cn.Scene(ch, impact_velocity=0.2, t_end=1.5 * c["contact_time"], n_out=5)
    errs = []
    for dt in (c["contact_time"] / 100, c["contact_time"] / 200):
        ev = locate_events(cn.solve(scene, method="verlet", dt=dt))
        errs.append(abs(ev.opening_time.item() / c["contact_time"] - 1))
    assert errs[0] < 1e-3 and 3.0 < errs[0] / errs[1] < 5.0      # second order
    # the trial times are the locator's own: the scene's output grid does not enter
    again = locate_events(cn.solve(scene.with_(n_out=101), method="verlet", dt=c["contact_time"] / 200))
    assert again.opening_time.item() == ev.opening_time.item()


def _chain_scene(n_out):
    return cn.Scene(cn.Chain.uniform(20, radius=4e-3), impact_velocity=0.2, t_end=2.5e-4, n_out=n_out)


@pytest.mark.parametrize("method", ["dp5", "RK45", "cvode-adams"])
def test_events_do_not_depend_on_the_output_grid(method):
    evs = [locate_events(cn.solve(_chain_scene(n), method=method, rtol=1e-8), beads=[3, 10, 17])
           for n in (7, 1201)]
    for name in evs[0].data_vars:
        a, b = evs[0][name].values, evs[1][name].values
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        ok = np.isfinite(a)
        assert np.all(np.abs(a[ok] - b[ok]) <= 1e-15 * np.max(np.abs(b[ok]), initial=1e-300)), name


def test_events_agree_with_a_fine_grid_search():
    scene = _chain_scene(40001).with_(beads=[10], quantities=("velocity",))
    traj = cn.solve(scene, method="dp5", rtol=1e-10)
    ev = locate_events(cn.solve(_chain_scene(11), method="dp5", rtol=1e-10), beads=[10])
    t, v = traj.time, traj.velocity[:, 0]
    h = t[1] - t[0]
    j = int(np.argmax(v))
    # a parabola through the three samples around the grid maximum
    d = 0.5 * (v[j - 1] - v[j + 1]) / (v[j - 1] - 2 * v[j] + v[j + 1])
    assert abs(ev.peak_velocity_time.item() - (t[j] + d * h)) < 1e-3 * h
    assert abs(ev.peak_velocity.item() / v[j] - 1) < 1e-7
    assert ev.peak_velocity.item() >= v.max()                       # the grid only samples the peak
    thr = ev.arrival_threshold.item()
    k = int(np.flatnonzero(v >= thr)[0])
    t_lin = t[k - 1] + (thr - v[k - 1]) / (v[k] - v[k - 1]) * h
    assert abs(ev.arrival_time.item() - t_lin) < 1e-2 * h
    assert abs(thr / (0.01 * ev.peak_velocity.item()) - 1) < 1e-14


def test_events_that_do_not_happen_are_nan_and_edges_are_reported():
    scene = cn.Scene(cn.Chain.uniform(30, radius=4e-3), impact_velocity=0.2, t_end=3e-5, n_out=3)
    ev = locate_events(cn.solve(scene, method="dp5", rtol=1e-8), beads=[1, 2, 29, 30])
    assert math.isnan(ev.arrival_time.sel(bead=30).item())
    assert math.isnan(ev.closing_time.sel(contact=29).item())
    assert ev.arrival_time.sel(bead=1).item() == 0.0
    assert ev.peak_displacement_time.sel(bead=2).item() == scene.t_end     # still moving on
    assert 0.0 < ev.closing_time.sel(contact=1).item() < 1e-12         # bead 1 starts pressing at once


def test_states_at_reproduce_the_recorded_trajectory():
    scene = _chain_scene(13)
    traj = cn.solve(scene, method="dp5", rtol=1e-8)
    Y = states_at(traj, traj.time[::-1])[::-1]
    assert np.array_equal(Y[:, 0::2], traj.displacement)
    assert np.array_equal(Y[:, 1::2], traj.velocity)


def test_bad_event_arguments_are_input_errors():
    traj = cn.solve(_chain_scene(5), method="dp5")
    with pytest.raises(InputError, match="^resolution"):
        locate_events(traj, resolution=0)
    with pytest.raises(InputError, match="^arrival_on"):
        locate_events(traj, arrival_on="force")
    with pytest.raises(InputError, match="^beads: label 21"):
        locate_events(traj, beads=[21])
    with pytest.raises(InputError, match="^contacts"):
        locate_events(traj, contacts=[20])
    with pytest.raises(InputError, match="^fraction"):
        cn.arrival_times(traj, fraction=1.5)
    with pytest.raises(InputError, match="^times"):
        states_at(traj, [1.0])
    with pytest.raises(InputError, match="^source"):
        locate_events("traj.nc")
