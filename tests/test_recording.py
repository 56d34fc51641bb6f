"""The compiled loops' compact output rows: the recorded arrays of whole states, from a few beads' rows."""

import math
import warnings

import numpy as np
import pytest

import chainode as cn
from chainode import _rows, kernel
from chainode._jit import subnormals_flushed
from chainode.solvers import compiled
from chainode.trajectory import Recorder

ALL = ("displacement", "velocity", "force", "overlap", "energy", "sensor")
D = 8e-3          # bead diameter of Chain.uniform's default radius, m


def _solitary_time(n_beads: float, v_m: float = 0.13) -> float:
    """Time (s) for a solitary wave of peak bead velocity ``v_m`` (m s-1) to cross ``n_beads`` steel beads."""
    chain = cn.Chain.uniform(2)
    c = math.sqrt(chain.k[0] * D**2.5 / chain.mass[0])
    return n_beads * D / ((16 / 25) ** 0.2 * c**0.8 * v_m**0.2)


def _short(chain, **kw):
    kw.setdefault("impact_velocity", 0.2)
    return {"chain": chain, "t_end": 4e-5, "n_out": 21, **kw}


SCENES = {
    "container": {"chain": cn.Chain.container(), "impact_velocity": 0.2, "t_end": 1.0102e-3, "n_out": 41},
    "walls, preload": _short(cn.Chain.uniform(24, left_wall="same", right_wall="rigid", static_force=2.0)),
    "striker": _short(cn.Chain.uniform(12), impact_velocity=0.0, striker=cn.Striker(radius=4e-3, velocity=0.3)),
    "mixed p": _short(cn.Chain.from_beads([2e-3] * 12, p=[1.5] * 6 + [2.5] * 5, k=[5e9] * 6 + [1e14] * 5,
                                          right_wall=cn.Wall(1e14, 2.5))),
    "viscoelastic, damped": _short(cn.Chain.uniform(16, radius=2e-3, law=cn.ViscoelasticHertz(damping_time=2e-7),
                                                    background_damping=2e-3, left_wall="rigid")),
    "fast, tracked": _short(cn.Chain.uniform(12, radius=2e-3, right_wall="rigid"), impact_velocity=20.0),
    "traverse": {"chain": cn.Chain.uniform(600), "impact_velocity": 0.2, "t_end": _solitary_time(450), "n_out": 9},
    "two beads": _short(cn.Chain.uniform(2, right_wall="rigid")),
}
RUNS = [("dp5", False), ("dp5", True), ("verlet", False), ("verlet", True)]


def _solve(scene, method, active):
    kw = {"rtol": 1e-8} if method == "dp5" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cn.SuspectResultWarning)
        return cn.solve(scene, method=method, active=active, **kw)


def _selections(M):
    sel = {"every bead": None, "ends": sorted({1, 2, max(M // 2, 1), max(M - 1, 1), M} & set(range(1, M + 1)))}
    if M >= 8:
        sel["gaps"] = [1, 3, 4, 7, M]
    return sel


def _from_whole_states(whole, scene, blocks):
    """What the full-row recorder makes of the whole states of the run ``whole`` (every bead recorded),
    given in the ``blocks`` ``(j0, n)`` the compiled run stored its rows in."""
    P = scene.kernel_params()
    Y = np.empty((whole.time.size, 2 * whole.bead.size + (whole.dissipated is not None)))
    Y[:, 0:2 * whole.bead.size:2] = whole.displacement
    Y[:, 1:2 * whole.bead.size:2] = whole.velocity
    if whole.dissipated is not None:
        Y[:, -1] = whole.dissipated
    rec = Recorder(scene, P)
    with subnormals_flushed():          # as in the compiled solve
        for j0, n in blocks:
            rec.record_many(j0, Y[j0:j0 + n])
    return rec


@pytest.fixture
def blocks(monkeypatch):
    """The ``(j0, n)`` of every call of :meth:`Recorder.record_rows` (the sensor's roundoff threshold is per call)."""
    seen = []
    record_rows = Recorder.record_rows

    def keep(self, j0, R):
        seen.append((j0, R.shape[0]))
        return record_rows(self, j0, R)

    monkeypatch.setattr(Recorder, "record_rows", keep)
    return seen


@pytest.mark.parametrize("method, active", RUNS)
@pytest.mark.parametrize("name", sorted(SCENES))
def test_compact_rows_record_what_whole_states_give(name, method, active, blocks):
    """Every recorded array, the energy and the tracked overlaps of a compact recording are those the
    recorder computes from the whole states, bit for bit, for every selection of beads."""
    spec = SCENES[name]
    whole = _solve(cn.Scene(quantities=("displacement", "velocity", "energy"), **spec), method, active)
    M = whole.bead.size
    for label, beads in _selections(spec["chain"].n_beads).items():
        scene = cn.Scene(quantities=ALL, beads=beads, **spec)
        blocks.clear()
        got = _solve(scene, method, active)
        assert got.stats.nsteps == whole.stats.nsteps and got.stats.nrhs == whole.stats.nrhs
        assert sum(n for _, n in blocks) == scene.times.size
        want = _from_whole_states(whole, scene, list(blocks))
        for q in ALL + ("dissipated",):
            a, b = getattr(got, q), getattr(want, q)
            assert (a is None) == (b is None), (label, q)
            if a is not None:
                np.testing.assert_array_equal(a, b, err_msg=f"{label}: {q}")
        assert (got.max_overlap is None) == (want.max_overlap is None)
        if want.max_overlap is not None:
            np.testing.assert_array_equal(got.max_overlap[0], want.max_overlap[0])
            np.testing.assert_array_equal(got.max_overlap[1:], want.max_overlap[1:])
        assert got.displacement.shape == (scene.times.size, M if beads is None else len(beads))
    if name == "fast, tracked":
        assert whole.max_overlap is not None           # the scene does exercise the overlap tracking


def test_sensor_force_at_the_ends_and_across_gaps_is_that_of_the_whole_chain():
    """The embedded-sensor force of the end beads (wall and free faces) and of beads whose neighbours are
    not recorded equals the whole chain's, column for column."""
    spec = SCENES["walls, preload"] | {"chain": cn.Chain.uniform(24, left_wall="same", static_force=2.0)}
    every = _solve(cn.Scene(quantities=("sensor", "force", "overlap"), **spec), "dp5", False)
    beads = [1, 3, 4, 7, 23, 24]
    some = _solve(cn.Scene(quantities=("sensor", "force", "overlap"), beads=beads, **spec), "dp5", False)
    cols = np.array(beads) - 1
    np.testing.assert_array_equal(some.sensor, every.sensor[:, cols])
    np.testing.assert_array_equal(some.force, every.force[:, cols[cols < 23]])
    np.testing.assert_array_equal(some.overlap, every.overlap[:, cols[cols < 23]])
    assert some.sensor[0, 0] > 0 and np.all(some.sensor[:, -1] > 0)     # the wall at rest, the static push


@pytest.mark.parametrize("method", ["dp5", "verlet"])
def test_output_buffer_does_not_grow_with_the_chain(method, monkeypatch):
    """A long chain recorded at 3 beads: the output rows hold those beads, not the chain."""
    shapes = []
    make = compiled._buffer

    def keep(*args, **kw):
        shapes.append(make(*args, **kw).shape)
        return np.empty(shapes[-1])

    monkeypatch.setattr(compiled, "_buffer", keep)
    for M in (2000, 20000):
        scene = cn.Scene(cn.Chain.uniform(M), impact_velocity=0.2, t_end=_solitary_time(60), n_out=101,
                         beads=[1, M // 2, M])
        _solve(scene, method, True)
    assert shapes[0] == shapes[1] == (101, _rows.row_width(3, work=False, sensor=False))


@pytest.mark.parametrize("method", ["dp5", "RK45"])
def test_a_chain_of_one_bead_records_no_contact_forces(method):
    """One bead has no bead–bead contact: its force and overlap arrays are empty, on the compiled
    path (compact rows) and on the whole-state path (``kernel.forces``) alike."""
    scene = cn.Scene(cn.Chain.uniform(1, right_wall="rigid"), impact_velocity=0.2, t_end=4e-5, n_out=5,
                     quantities=("displacement", "force", "overlap"))
    tr = cn.solve(scene, method, rtol=1e-9)
    assert tr.force.shape == (5, 0) and tr.overlap.shape == (5, 0)
    assert np.all(np.isfinite(tr.displacement)) and np.nanmax(tr.displacement) > 0.0


@pytest.mark.parametrize("method", ["dp5", "verlet", "DOP853"])
def test_one_bead_against_a_wall_senses_half_the_wall_force(method):
    """A single bead struck into a right wall: its left face is free, its right face carries the wall's
    force, so the sensor reads half of it, never a negative (pulling) force, on every recording path."""
    scene = cn.Scene(cn.Chain.uniform(1, radius=4e-3, right_wall="rigid"), impact_velocity=0.1, t_end=1e-4,
                     n_out=41, quantities=("displacement", "velocity", "sensor"))
    traj = cn.solve(scene, method, rtol=1e-10)
    P = scene.kernel_params()
    f_wall = kernel.wall_forces(np.ascontiguousarray(traj.displacement[:, 0]),
                                np.ascontiguousarray(traj.velocity[:, 0]), P, 1)
    assert f_wall.max() > 1.0                                  # the bead does hit the wall
    assert np.all(traj.sensor[:, 0] >= 0.0)
    np.testing.assert_allclose(traj.sensor[:, 0], 0.5 * f_wall, rtol=1e-12, atol=1e-12 * f_wall.max())


@pytest.mark.parametrize("method", ["dp5", "verlet", "DOP853", "cvode-adams"])
def test_every_recorded_array_is_nan_past_a_failed_run_and_finite_before(method):
    """The recorder does not fill its arrays in advance: a run stopped early gives NaN in every recorded
    array past its last output, and numbers before it, for every backend's way of recording."""
    if method.startswith("cvode") and method not in cn.available_methods():
        pytest.skip("no CVODE on this machine")
    scene = cn.Scene(quantities=ALL, **SCENES["viscoelastic, damped"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cn.SuspectResultWarning)
        full = cn.solve(scene, method=method)
        assert full.stats.success and full.dissipated is not None
        part = cn.solve(scene, method=method, raise_on_failure=False, max_num_steps=full.stats.nsteps // 2)
    assert not part.stats.success
    reached = part.time <= part.stats.t_reached
    assert 1 < reached.sum() < reached.size
    for name in (*ALL, "dissipated"):
        a = getattr(part, name)
        assert a is not None, name
        assert np.isfinite(a[reached]).all(), name
        assert np.isnan(a[~reached]).all(), name


def test_the_record_layout_is_computed_once_per_scene_and_names_the_rows_columns():
    from chainode.trajectory import record_layout

    chain = cn.Chain.uniform(10)
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=1e-5, beads=[2, 5, 10], quantities=("displacement", "force"))
    lay = record_layout(scene)
    assert record_layout(scene) is lay and record_layout(scene.with_(n_out=3)) is not lay
    assert lay.idx.tolist() == [1, 4, 9] and lay.cidx.tolist() == [1, 4]       # contact c joins beads c, c + 1
    assert lay.row_beads.tolist() == [1, 2, 4, 5, 9]                            # the contacts' right beads too
    assert np.array_equal(lay.idx_cols[0], [0, 4, 8]) and np.array_equal(lay.idx_cols[1], [1, 5, 9])
    every = record_layout(cn.Scene(chain, impact_velocity=0.1, t_end=1e-5))
    assert every.sel == slice(0, 10) and every.idx_cols == (slice(0, 19, 2), slice(1, 20, 2))
