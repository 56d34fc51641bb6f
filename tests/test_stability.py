"""Where methods fail: chainode must notice each failure and say so.

These tests assert the detection (status, message, warning, class), never a timing.
"""

import warnings

import numpy as np
import pytest

import chainode as cn
from chainode import benchmark as B

HAVE = set(cn.available_methods())
needs = pytest.mark.skipif


@pytest.fixture(scope="module")
def small_container():
    return cn.Scene(cn.Chain.container(3, 6, 3), impact_velocity=0.2,
                    t_end=cn.PROGRAM_UNITS.to_si(0.5, "time"), n_out=41)


def stiff(ratio: float) -> cn.Scene:
    base = B.benchmark_scene("stiff", quick=True)
    ch = base.chain
    heavy = ch.mass.max()
    mass = np.where(ch.radius < 1e-3, heavy / ratio, heavy)
    return base.with_(chain=cn.Chain(radius=ch.radius, mass=mass, k=ch.k, p=ch.p, static_force=ch.static_force))


@needs("verlet" not in HAVE, reason="needs the compiled Verlet")
def test_verlet_beyond_its_step_limit_fails_with_a_message(small_container):
    h = B.verlet_step_scale(small_container)
    bad = cn.solve(small_container, "verlet", dt=5 * h, raise_on_failure=False)
    assert not bad.stats.success and bad.stats.status < 0
    assert "stability" in bad.stats.message and bad.stats.message.startswith("dt")
    assert np.isnan(bad.displacement[-1]).all()          # NaN past the failure, not garbage
    with pytest.raises(cn.SolverError, match="stability"):
        cn.solve(small_container, "verlet", dt=5 * h)
    good = cn.solve(small_container, "verlet", dt=0.05 * h)
    assert good.stats.success and good.energy_error < 1e-3


@needs("dp5" not in HAVE, reason="needs the compiled DP5")
def test_stiff_chain_explicit_steps_grow_with_the_fast_frequency():
    """The light beads' frequency grows as (mass ratio)^1/2; an explicit method's steps follow."""
    n = {r: cn.solve(stiff(r), "dp5", rtol=1e-3, energy_bound=None).stats.nsteps for r in (1e2, 1e4)}
    assert n[1e4] / n[1e2] > 0.5 * np.sqrt(1e4 / 1e2)
    # a step budget turns the explosion into a reported failure
    tr = cn.solve(stiff(1e4), "dp5", rtol=1e-3, max_num_steps=n[1e2], raise_on_failure=False)
    assert not tr.stats.success and tr.stats.status < 0 and "max_num_steps" in tr.stats.message
    assert tr.stats.t_reached < tr.scene.t_end


def test_loose_tolerance_is_flagged_silently_wrong(small_container):
    ref = B.make_reference(small_container, methods=("DOP853", "LSODA"), rtol=1e-12)
    with pytest.warns(cn.SuspectResultWarning, match="energy"):
        tr = cn.solve(small_container, "RK45", rtol=3e-2)
    assert tr.stats.success and tr.stats.suspect and tr.stats.energy_error > 1e-3
    err = B.displacement_error(tr, ref)
    assert err > 100 * 3e-2 * 1e-3        # the result is off, while the solver said success
    assert B.classify(tr.stats.success, tr.stats.suspect, err, 3e-2, ref.uncertainty) == B.SILENTLY_WRONG
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tight = cn.solve(small_container, "RK45", rtol=1e-8)
    assert not tight.stats.suspect
    assert B.classify(True, False, B.displacement_error(tight, ref), 1e-8, ref.uncertainty) == B.OK


@needs(not {"cvode-bdf", "verlet"} <= HAVE, reason="needs CVODE and Verlet")
def test_bdf_damps_energy_on_long_runs_while_verlet_stays_bounded():
    chain = cn.Chain.uniform(5, 4e-3, left_wall="same", right_wall="same", static_force=10.0)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=5e-3, n_out=201)

    def drift(tr):
        e = (tr.energy - tr.energy[0]) / tr.energy[0]
        n = e.size
        return e, np.mean(np.abs(e[3 * n // 4:])) / np.mean(np.abs(e[n // 4:n // 2]))

    bdf = cn.solve(scene, "cvode-bdf", rtol=1e-6, energy_bound=None)
    e, growth = drift(bdf)
    assert e[-1] < 0 and e[-1] < e[e.size // 2] < 0      # energy lost, more and more
    assert growth > 1.5                                  # secular: it keeps growing with time
    with pytest.warns(cn.SuspectResultWarning):          # detected by the energy check
        cn.solve(scene, "cvode-bdf", rtol=1e-6, energy_bound=0.5 * abs(e).max())
    ver = cn.solve(scene, "verlet", dt=0.05 * B.verlet_step_scale(scene), energy_bound=None)
    ev, growth_v = drift(ver)
    assert growth_v < 1.5 and np.abs(ev[ev.size // 2:]).max() < 2 * np.abs(ev[: ev.size // 2]).max()


@needs("cvode-adams" not in HAVE, reason="needs CVODE")
def test_cvode_out_of_steps_is_reported(small_container):
    tr = cn.solve(small_container, "cvode-adams", rtol=1e-8, max_num_steps=30, raise_on_failure=False)
    assert not tr.stats.success and tr.stats.status < 0
    assert "max_num_steps" in tr.stats.message
    with pytest.raises(cn.SolverError) as info:
        cn.solve(small_container, "cvode-adams", rtol=1e-8, max_num_steps=30)
    part = info.value.trajectory
    reached = part.time <= info.value.t_reached
    assert np.isfinite(part.displacement[reached]).all() and np.isnan(part.displacement[~reached]).all()
