"""The solver base: one result code per outcome for every backend, one set of option checks, reports not raises."""

import numpy as np
import pytest

import chainode as cn
from chainode.solvers import Result, get_method
from chainode.solvers.base import MAX_NUM_STEPS, SUCCESS_MESSAGE, parse_options

ADAPTIVE = ["DOP853", "RK45", "LSODA", "Radau", "dp5", "cvode-adams", "cvode-bdf"]


def scene():
    return cn.Scene(cn.Chain.uniform(6), impact_velocity=0.2, t_end=1e-4, n_out=11)


def test_every_result_has_a_message_and_every_failure_a_remedy():
    for r in Result:
        assert r.message and Result.from_status(int(r)) is r
        assert bool(r.remedy) is (r is not Result.SUCCESSFUL)
        assert r.success is (r is Result.SUCCESSFUL) and (int(r) < 0) is not r.success
    assert Result.from_status(-12345) is Result.SOLVER_FAILED
    assert Result.SUCCESSFUL.message == SUCCESS_MESSAGE


@pytest.mark.parametrize("method", ["DOP853", "RK45", "LSODA", "dp5", "verlet", "cvode-adams", "cvode-bdf"])
def test_the_step_limit_is_the_same_result_for_every_backend(method):
    traj = cn.solve(scene(), method=method, max_num_steps=3, raise_on_failure=False)
    s = traj.stats
    assert not s.success and s.status == Result.MAX_STEPS_REACHED and s.extra["result"] == "MAX_STEPS_REACHED"
    assert "max_num_steps" in s.message and Result.MAX_STEPS_REACHED.remedy in s.message
    ok = cn.solve(scene(), method=method)
    assert ok.stats.status == Result.SUCCESSFUL and ok.stats.message == SUCCESS_MESSAGE
    assert ok.stats.extra["result"] == "SUCCESSFUL"


def test_a_sweep_over_method_stores_comparable_results_by_name(tmp_path):
    spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 5, "t_end": 1e-4, "n_out": 5,
                              "options": {"max_num_steps": 3}},
                        grid={"method": ["dp5", "RK45", "cvode-adams"]}, block_size=3)
    cn.sweep(spec, tmp_path / "s", workers=1, progress=False)
    ds = cn.open_sweep(tmp_path / "s")
    assert ds["status"].values.tolist() == [int(Result.MAX_STEPS_REACHED)] * 3
    assert ds["result"].values.tolist() == ["MAX_STEPS_REACHED"] * 3
    one = cn.to_dataset(cn.solve(scene(), method="dp5", max_num_steps=3, raise_on_failure=False))
    assert one["result"].values.tolist() == ["MAX_STEPS_REACHED"]
    path = cn.save_dataset(one, tmp_path / "one.nc")
    assert cn.load_dataset(path)["result"].values.tolist() == ["MAX_STEPS_REACHED"]


@pytest.mark.parametrize("method", ADAPTIVE)
@pytest.mark.parametrize("option, value, text", [
    ("first_step", 1.0, "^first_step: .* exceeds the time window"),
    ("first_step", -1e-6, "^first_step: must be > 0"),
    ("max_step", 1e-12, "^max_step: .* more than max_num_steps"),
    ("max_num_steps", 0, "^max_num_steps: expected a whole number >= 1"),
])
def test_the_shared_options_get_the_same_checks_on_every_backend(method, option, value, text):
    with pytest.raises(cn.InputError, match=text):
        cn.solve(scene(), method=method, **{option: value})


def test_min_step_is_checked_against_the_window_and_max_step():
    with pytest.raises(cn.InputError, match="^min_step: .* exceeds the time window"):
        parse_options({"min_step": 1.0}, 1e-3)
    with pytest.raises(cn.InputError, match="^min_step: .* exceeds max_step"):
        parse_options({"min_step": 1e-5, "max_step": 1e-6}, 1e-3)
    o = parse_options({"max_step": np.inf}, 1e-3)
    assert o.max_step is None and o.max_num_steps == MAX_NUM_STEPS


@pytest.mark.parametrize("method", ["RK45", "dp5", "verlet", "cvode-adams"])
def test_backends_report_a_failure_and_only_solve_raises(method):
    info = get_method(method)
    sc = scene()
    atol = cn.solvers.resolve_atol(sc, 1e-8, None)
    traj = info.run(sc, 1e-8 if info.adaptive else float("nan"), atol, {"max_num_steps": 2})
    assert not traj.stats.success and traj.stats.status == Result.MAX_STEPS_REACHED
    with pytest.raises(cn.SolverError, match="MAX_STEPS_REACHED") as err:
        cn.solve(sc, method=method, max_num_steps=2)
    assert err.value.status == Result.MAX_STEPS_REACHED


def test_the_result_table_of_the_docs_is_the_enum():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "solvers.rst").read_text(encoding="utf-8")
    rows = re.findall(r"^``([A-Z_]+)``\s+([−-]?\d+)\s", text, flags=re.M)
    assert {name: int(v.replace("−", "-")) for name, v in rows} == {r.name: int(r) for r in Result}


def test_the_compact_tolerance_is_the_per_state_one():
    """The default and a scalar atol come compact (one value per kind of state); expanded, they are the
    per-state arrays entry for entry; an array stays whole; bad ones are refused as before."""
    from chainode.solvers.api import resolve_tolerance
    from chainode.solvers.base import StateTolerance, scalar_atol

    for chain in (cn.Chain.container(), cn.Chain.uniform(7, background_damping=0.1)):
        sc = cn.Scene(chain, impact_velocity=0.2, t_end=4e-5, n_out=5)
        M, work = chain.n_beads, int(sc.kernel_params().dissipative)
        xs, vs = sc.characteristic_scales()
        tol = resolve_tolerance(sc, 1e-8, None)
        assert tol.compact and tol.values.size == 2 + work and tol.size == 2 * M + work
        full = np.asarray(tol)
        assert full.shape == (2 * M + work,)
        assert np.all(full[0:2 * M:2] == 1e-8 * xs / np.sqrt(2 * M))
        assert np.all(full[1:2 * M:2] == 1e-8 * vs / np.sqrt(2 * M))
        np.testing.assert_array_equal(full, cn.solvers.resolve_atol(sc, 1e-8, None))
        np.testing.assert_array_equal(np.asarray(tol / 100.0), full / 100.0)
        assert scalar_atol(tol) == scalar_atol(full)
        s = resolve_tolerance(sc, 1e-8, 1e-9)
        assert s.compact and np.all(s.expand()[:2 * M] == 1e-9) and scalar_atol(s) == (None if work else 1e-9)
        arr = np.linspace(1e-10, 2e-10, 2 * M)
        a = resolve_tolerance(sc, 1e-8, arr)
        assert not a.compact and np.array_equal(a.expand()[:2 * M], arr)
        assert resolve_tolerance(sc, 1e-8, tol) is tol
        for bad, match in ((-1e-9, "atol"), (0.0, "atol"), (np.nan, "atol"), (np.ones(3), "atol"),
                           (np.full(2 * M, -1.0), "atol"), ([[1e-9]], "atol")):
            with pytest.raises(cn.InputError, match=match):
                resolve_tolerance(sc, 1e-8, bad)
            with pytest.raises(cn.InputError, match=match):
                cn.solve(sc, "dp5", atol=bad)
    with pytest.raises(cn.InputError, match="atol"):
        StateTolerance(np.ones(5), n_beads=3)
    sc = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.2, t_end=4e-5, n_out=5)
    for bad in ([-1e-9, 1e-9], [np.inf, 1e-9], [1e-9, np.nan, 1e-9, 1e-9, 1e-9, 1e-9]):
        with pytest.raises(cn.InputError, match="atol"):
            cn.solve(sc, "dp5", atol=StateTolerance(bad, n_beads=3))
    one = StateTolerance([1e-9, 2e-9], n_beads=1)
    assert one.compact and one.expand().tolist() == [1e-9, 2e-9]
    with pytest.raises(cn.InputError, match=r"atol: a StateTolerance of a chain of 5 beads, for a scene of 3"):
        cn.solve(sc, "dp5", atol=StateTolerance([1e-9, 1e-9], n_beads=5))


def test_the_default_tolerance_is_made_once_per_scene_and_rtol():
    """Every solve of a scene at one rtol shares its default tolerance (and the whole array the full-chain
    loop reads); another rtol or another scene gets its own, with the values of resolve_atol."""
    from chainode.solvers.api import resolve_tolerance
    from chainode.solvers.base import StateTolerance, scalar_atol

    sc = cn.Scene(cn.Chain.uniform(5), impact_velocity=0.2, t_end=4e-5, n_out=5)
    a, b = resolve_tolerance(sc, 1e-8, None), resolve_tolerance(sc, 1e-8, None)
    c = resolve_tolerance(sc, 1e-9, None)
    assert a is b and c is not a and resolve_tolerance(sc.with_(n_out=6), 1e-8, None) is not a
    np.testing.assert_array_equal(c.expand(), cn.solvers.resolve_atol(sc, 1e-9, None))
    assert a.whole() is a.whole() and np.array_equal(a.whole(), a.expand()) and a.expand() is not a.expand()
    # rtol NaN (no number to key a memo by) is computed each time, and stays NaN
    assert np.all(np.isnan(resolve_tolerance(sc, float("nan"), None).values))
    # the shared scalar: the value every state shares, else None, the same as from the whole array
    for values, n, work in (([1e-9, 1e-9], 3, 0), ([1e-9, 2e-9], 3, 0), ([1e-9, 1e-9, 1e-9], 3, 1),
                            ([1e-9, 1e-9, 3e-9], 3, 1), (np.full(6, 4e-9), 3, 0), (np.arange(1.0, 7.0), 3, 0)):
        tol = StateTolerance(values, n, work)
        assert tol.scalar == scalar_atol(tol) == scalar_atol(tol.expand())
        assert tol.scalar == (float(np.asarray(values)[0]) if np.ptp(values) == 0 else None)


def test_the_energy_change_is_the_numpy_expression_to_the_bit():
    """kernel.energy_change (Trajectory.energy_error's one pass) against max|e - e0|/|e0| over the finite
    entries, on random series with NaN, inf and zero starts."""
    from chainode import kernel

    def numpy_change(e):
        e = e[np.isfinite(e)]
        if e.size == 0:
            return np.nan
        return float(np.max(np.abs(e - e[0])) / (abs(e[0]) if e[0] != 0 else 1.0))

    rng = np.random.default_rng(7)
    for _ in range(500):
        n = int(rng.integers(0, 9))
        e = rng.normal(size=n) * 10.0 ** rng.integers(-12, 6)
        if n and rng.random() < 0.4:
            e[rng.integers(0, n)] = np.nan
        if n and rng.random() < 0.2:
            e[0] = 0.0
        if n and rng.random() < 0.1:
            e[rng.integers(0, n)] = -np.inf
        got, want = kernel.energy_change(e), numpy_change(e)
        assert got == want or (np.isnan(got) and np.isnan(want)), (e, got, want)
    assert kernel.energy_change(np.array([2.0, 1.0, 3.0])[::2]) == 0.5          # a strided view
    assert np.isnan(kernel.energy_change(np.full(3, np.nan)))


def test_the_initial_state_and_energy_of_a_part_of_the_chain():
    """A part of the initial state is that part of the whole one; the initial energy (not built from the
    whole state) is the kernel's energy of it, to the bit, on every kind of scene."""
    from chainode import kernel

    scenes = [cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=1e-4),
              cn.Scene(cn.Chain.uniform(9, left_wall="rigid", right_wall="same", static_force=2.0),
                       impact_velocity=0.3, t_end=1e-4),
              cn.Scene(cn.Chain.uniform(9, static_force=2.0), impact_velocity=-0.1, t_end=1e-4),
              cn.Scene(cn.Chain.uniform(6, background_damping=0.1, gap=1e-7), impact_velocity=0.2, t_end=1e-4),
              cn.Scene(cn.Chain.uniform(5), striker=cn.Striker(radius=6e-3, velocity=0.4), impact_velocity=0.1,
                       t_end=1e-4),
              cn.Scene(cn.Chain.uniform(1), impact_velocity=0.2, t_end=1e-4),
              cn.Scene(cn.Chain.uniform(4), t_end=1e-4)]
    for sc in scenes:
        y = sc.initial_state()
        n = sc.model_chain.n_beads
        assert sc.initial_energy() == kernel.energy(y, sc.kernel_params())
        assert sc.initial_extent <= n and not np.any(y[2 * sc.initial_extent:])
        for a, b in ((0, n), (0, sc.initial_extent), (1, n), (n, n)):
            np.testing.assert_array_equal(sc.initial_state(a, b), y[2 * a:2 * b])
        for a, b in ((-1, n), (2, 1), (0, n + 1), (0.5, n)):
            with pytest.raises(cn.InputError, match="start, stop"):
                sc.initial_state(a, b)
