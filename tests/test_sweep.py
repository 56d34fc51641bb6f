"""Parameter sweeps: executors agree, interrupted sweeps resume, failures are recorded."""

import json
import os
import re
import sys

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode.cli import main
from chainode.sweeps import SweepSpec, open_sweep, scene_from_params, solver_settings, sweep

#: A five-bead steel chain struck at lam * 0.2 m/s; the wave leaves bead 5 before t_end.
BASE = {"chain": "uniform", "n_beads": 5, "radius": 4e-3, "t_end": 1.5e-4, "n_out": 21, "method": "RK45"}


def tiny_spec(**changes):
    """Every point solved directly (test_sweep_symmetry covers the rescaled points)."""
    kw = {"base": BASE, "grid": {"lam": [1.0, 2.0, 3.0, 4.0], "rtol": [1e-6, 1e-8]}, "block_size": 3,
          "use_symmetry": False}
    kw.update(changes)
    return SweepSpec(**kw)


def drop_timing(ds):
    """The dataset without the one thing that differs between identical runs: wall time."""
    return ds.drop_vars("wall_time")


def counting_builder(params):
    """A builder that appends one line per scene it builds to params['log'] (any process)."""
    params = dict(params)
    warmed = params.get("method", "RK45").lower() in sys.modules["chainode.sweeps.worker"]._WARM
    with open(params.pop("log"), "a") as f:
        f.write(f"{os.getpid()} {int(warmed)}\n")
    return scene_from_params(params)


def n_built(log):
    return len(log.read_text().splitlines()) if log.exists() else 0


def worker_lines(log, parent=None):
    """(pid, warmed) of every scene built outside the process ``parent``."""
    rows = [tuple(map(int, line.split())) for line in log.read_text().splitlines()]
    return [r for r in rows if r[0] != (parent or os.getpid())]


# ----------------------------------------------------------------------------- the data
def test_each_point_is_the_solve_of_its_scene(tmp_path):
    spec = tiny_spec()
    r = sweep(spec, tmp_path / "s", workers=1, progress=False)
    assert (r.n_points, r.n_blocks, r.computed, r.resumed, r.failed, r.complete) == (8, 3, 8, 0, 0, True)
    ds = open_sweep(tmp_path / "s")
    assert dict(ds.sizes) == {"point": 8, "time": 21, "bead": 5}
    np.testing.assert_array_equal(ds.lam, [1, 1, 2, 2, 3, 3, 4, 4])   # the last grid axis varies fastest
    np.testing.assert_array_equal(ds.rtol, [1e-6, 1e-8] * 4)
    np.testing.assert_array_equal(ds.point, np.arange(8))
    for i in (0, 5, 7):
        params = spec.point_params(i)
        traj = cn.solve(scene_from_params(params), **solver_settings(params))
        np.testing.assert_array_equal(ds.displacement.isel(point=i), traj.displacement)
        np.testing.assert_array_equal(ds.velocity.isel(point=i), traj.velocity)
        assert int(ds.nrhs[i]) == traj.stats.nrhs
        assert ds.impact_velocity[i] == pytest.approx(0.2 * params["lam"], rel=1e-15)
    # every point is a physical run: energy conserved to the tolerance, momentum passed down the chain
    assert (ds.success == 1).all()
    assert float(ds.energy_error.where(ds.rtol == 1e-8).max()) < 1e-5
    assert (ds.velocity.isel(time=-1, bead=-1) > 0).all()
    cfg = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert cfg["n_points"] == 8 and cfg["swept"] == ["lam", "rtol"] and cfg["spec"]["base"]["n_beads"] == 5


def test_process_pool_and_dask_cluster_give_identical_data(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = tiny_spec()
    sweep(spec, tmp_path / "pool", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False}) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert all(w["host"] == "127.0.0.1" for w in cluster.scheduler_info["workers"].values())
        r = sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert r.computed == 8 and r.complete
    a, b = open_sweep(tmp_path / "pool"), open_sweep(tmp_path / "dask")
    xr.testing.assert_identical(drop_timing(a), drop_timing(b))
    inline = open_sweep(tmp_path / "pool")  # and the same as one process alone
    sweep(spec, tmp_path / "one", workers=1, progress=False)
    xr.testing.assert_identical(drop_timing(inline), drop_timing(open_sweep(tmp_path / "one")))


# ----------------------------------------------------------------------------- resuming
def test_interrupted_sweep_resumes_without_recomputing_or_losing(tmp_path):
    log = tmp_path / "built.log"
    spec = tiny_spec(base={**BASE, "log": str(log)}, builder=f"{__name__}:counting_builder", block_size=2)
    out = tmp_path / "s"
    assert spec.n_blocks == 4

    first = sweep(spec, out, workers=2, max_blocks=1, progress=False)
    assert (first.computed, first.resumed, first.complete) == (2, 0, False)
    built_first = n_built(log)

    def interrupt(block):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # stopped right after the next block is on disk
        sweep(spec, out, workers=2, on_block=interrupt, progress=False)
    blocks = sorted(out.glob("block_*.nc"))
    assert len(blocks) == 2
    assert not list(out.glob("*.tmp"))
    stamps = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in blocks}
    with pytest.raises(cn.DataError, match=r"^path: the sweep is incomplete: 2 of 4 blocks missing"):
        open_sweep(out)
    assert open_sweep(out, partial=True).sizes["point"] == 4

    built_before = n_built(log)
    last = sweep(spec, out, workers=2, progress=False)
    # the 4 points of the two blocks on disk are resumed, and so is any point of a third block that
    # reached the point journal before the interrupt took effect (a race on a loaded machine)
    assert last.complete and last.computed + last.resumed == 8 and 4 <= last.resumed <= 6
    # every scene built in the resumed run belongs to a point not yet written (the template point
    # is built once more in the parent to learn what is recorded)
    assert n_built(log) - built_before == last.computed + 1
    assert built_first == 2 + 1
    # the workers loaded the compiled code before their first point (once per process, by a warm-up)
    rows = worker_lines(log)
    assert rows and all(warmed for _, warmed in rows)
    for p in blocks:  # the finished blocks were left alone
        assert (p.stat().st_ino, p.stat().st_mtime_ns) == stamps[p.name]
    again = sweep(spec, out, workers=2, progress=False)
    assert (again.computed, again.resumed) == (0, 8)

    whole = tmp_path / "whole"
    sweep(spec, whole, workers=1, progress=False)
    xr.testing.assert_identical(drop_timing(open_sweep(out)), drop_timing(open_sweep(whole)))


def test_a_directory_holding_another_sweep_is_refused(tmp_path):
    sweep(tiny_spec(grid={"lam": [1.0, 2.0]}), tmp_path / "s", workers=1, progress=False)
    with pytest.raises(cn.InputError, match=r"^out: .* holds a different sweep"):
        sweep(tiny_spec(grid={"lam": [1.0, 3.0]}), tmp_path / "s", workers=1, progress=False)


# ----------------------------------------------------------------------------- failures
def test_failed_points_are_recorded_and_the_sweep_goes_on(tmp_path):
    points = [
        {"lam": 1.0},
        {"n_beads": 0},                                  # the builder raises InputError
        {"method": "no-such-method"},                    # solve raises InputError
        {"options": {"max_num_steps": 2}},               # the solver stops: a flagged failure
        {"rtol": 1e-20},                                 # a tolerance no method honours
        {"lam": 2.0},
    ]
    r = sweep(SweepSpec(base=BASE, points=points, block_size=4), tmp_path / "s", workers=2, progress=False)
    assert (r.computed, r.failed, r.complete) == (6, 4, True)
    ds = open_sweep(tmp_path / "s")
    np.testing.assert_array_equal(ds.success, [1, 0, 0, 0, 0, 1])
    msg = [str(m) for m in ds.message.values]
    assert msg[1].startswith("InputError: n_beads:")
    assert msg[2].startswith("InputError: method: unknown method 'no-such-method'")
    assert "max_num_steps" in msg[3]
    assert msg[4].startswith("InputError: rtol:")
    np.testing.assert_array_equal(ds.status[[1, 2, 4]], [-100, -100, -100])
    assert int(ds.status[3]) < 0
    assert np.isnan(ds.displacement[[1, 2, 4]]).all()
    t_reached = float(ds.t_reached[3])   # the partial run keeps what it reached, NaN after
    assert 0 < t_reached < BASE["t_end"]
    assert np.isnan(ds.displacement[3].where(ds.time > t_reached, drop=True)).all()
    assert np.isfinite(ds.displacement[[0, 5]]).all()
    assert json.loads(str(ds.options.values[3])) == {"max_num_steps": 2}


# ----------------------------------------------------------------------------- configuration
def write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize("toml,name", [
    ("[base]\nlamda = 2.0\n", "base.lamda"),
    ("[gird]\nlam = [1.0]\n", "gird"),
    ("[sweep]\nblocksize = 4\n", "sweep.blocksize"),
    ("[grid]\nlam = {start = 1.0, stop = 2.0}\n", "grid.lam"),
    ("[grid]\nlam = {start = 1.0, stop = 2.0, num = 3, step = 1}\n", "grid.lam.step"),
    ("[grid]\nbeads = [[1], [2]]\n", "grid.beads"),
    ("[[points]]\nlam = 1.0\nspeed = 3\n", "points[0].speed"),
    ("[base]\nmaterial = {youngs_modulus = 2e11, poisson = 0.3, density = 7800.0}\n", "base.material.poisson"),
    ("[base]\nchain = \"uniform\"\nn_middle = 4\n", "n_middle"),
    ("[base]\nr_small = 1e-3\nradius_ratio = 0.5\n", "radius_ratio"),
    ("[base]\nrtol = \"tight\"\n", "base.rtol"),
    ("[grid]\nlam = [1.0]\n[[points]]\nlam = 2.0\n", "points[0].lam"),
    ("[sweep]\nblock_size = 0\n", "block_size"),
    *[(f"[sweep]\ncomplevel = {v}\n", "complevel") for v in ("-1", "5", "1.5", "true", '"2"')],
])
def test_config_errors_name_the_key(tmp_path, toml, name):
    path = write(tmp_path / "c.toml", toml)
    with pytest.raises(cn.InputError, match="^" + re.escape(name) + ":"):
        cn.load_sweep_config(path)


def test_cli_sweep_on_a_local_dask_cluster_scales_the_window(tmp_path, capsys):
    pytest.importorskip("distributed")
    cfg = write(tmp_path / "lam.toml", """
[sweep]
block_size = 2
[base]
chain = "uniform"
n_beads = 5
t_end = 1.5e-4
n_out = 11
scale_time = true
method = "RK45"
rtol = 1e-10
[grid]
lam = [1.0, 2.0, 8.0]
""")
    out = tmp_path / "out"
    assert main(["sweep", str(cfg), "--out", str(out), "--local-dask", "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "3 points in 2 blocks" in text and "computed 3 points (0 failed)" in text
    assert json.loads((out / "sweep.json").read_text())["spec"]["grid"] == {"lam": [1.0, 2.0, 8.0]}
    ds = open_sweep(out)
    assert ds.attrs["time_mapping"] == "scaled"
    lam = ds.lam
    np.testing.assert_allclose(ds.time_phys, (ds.time * lam ** -0.2).transpose("point", "time"), rtol=1e-14)
    # Hertz self-similarity: X(t; lam v0) = lam^(4/5) X(lam^(1/5) t; v0), sampled on one scaled grid
    scaled = ds.displacement / lam**0.8
    ref = scaled.sel(point=0)
    err = float(np.abs(scaled - ref).max() / np.abs(ref).max())
    assert err < 1e-6
    assert main(["sweep", str(cfg), "--out", str(out), "--workers", "1"]) == 0   # resumed: nothing to do
    assert "computed 0 points (0 failed), 3 already done" in capsys.readouterr().out


def test_cli_reports_an_unknown_key(tmp_path, capsys):
    cfg = write(tmp_path / "bad.toml", "[base]\nvelocity = 0.2\n")
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "o")]) == 1
    assert "chainode: error: base.velocity: unknown parameter" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_example_study_config_builds_its_scenes():
    here = os.path.dirname(__file__)
    spec = cn.load_sweep_config(os.path.join(here, "..", "studies", "sweep_container_lambda.toml"))
    assert spec.swept == ("lam",) and spec.n_points == 64
    last = scene_from_params(spec.point_params(spec.n_points - 1))
    assert last.chain.n_beads == 140
    assert last.impact_velocity == pytest.approx(8 * 0.2)
    assert last.t_end == pytest.approx(2.0204e-3 * 8 ** -0.2, rel=1e-14)


def test_a_sweep_over_the_bead_radius_keeps_both_radii(tmp_path):
    """Sweeping ``radius`` (also the name of the per-bead radii) writes and reads: the swept value along
    ``point``, the beads' radii as ``bead_radius`` (point, bead), equal to it on a uniform chain."""
    spec = SweepSpec(base={**BASE, "method": "dp5"}, grid={"radius": [2e-3, 3e-3, 4e-3]}, block_size=2)
    res = sweep(spec, tmp_path / "r", workers=1)
    assert res.complete
    ds = open_sweep(tmp_path / "r")
    assert ds["radius"].dims == ("point",) and ds["bead_radius"].dims == ("point", "bead")
    np.testing.assert_array_equal(ds["bead_radius"].values, np.repeat(ds["radius"].values[:, None], 5, axis=1))
    m = ds["mass"]                                      # not swept: keeps its name, varies with the radius
    assert m.dims == ("point", "bead")
    assert float(m.isel(point=0, bead=0)) == pytest.approx(float(m.isel(point=1, bead=0)) * (2 / 3) ** 3, rel=1e-12)
    assert ds["displacement"].sizes["point"] == 3


def test_a_builder_parameter_named_like_a_file_variable_is_refused_before_solving(tmp_path):
    with pytest.raises(cn.InputError, match=r"grid\.energy: 'energy' is the name of a dim or variable"):
        SweepSpec(base={**BASE, "tag": "x"}, grid={"energy": [1.0, 2.0]}, builder="chainode.params:scene_from_params")
    with pytest.raises(cn.InputError, match=r"points\[0\]\.status: "):
        SweepSpec(base={**BASE, "tag": "x"}, points=[{"status": 1}], builder="chainode.params:scene_from_params")
