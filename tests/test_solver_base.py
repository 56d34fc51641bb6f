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
