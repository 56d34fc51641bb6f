"""Trajectory datasets (lam, time, bead) and their netCDF files."""

from __future__ import annotations

import json
import os
import tracemalloc

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode.cli import main
from chainode.dataset import SCHEMA_VERSION, provenance, scaled_output_times
from chainode.netcdf import REQUIRED_ATTRS, REQUIRED_VARIABLES
from chainode.trajectory import Recorder

LAMS = (1.0, 2.0, 8.0)
ALL_QUANTITIES = ("displacement", "velocity", "force", "overlap", "energy")


def small_scene(v: float = 0.1, **kw) -> cn.Scene:
    """Five steel beads struck at ``v`` (m s-1): the wave crosses them in about 40 µs."""
    base = dict(t_end=4e-5, n_out=21, quantities=ALL_QUANTITIES)
    base.update(kw)
    return cn.Scene(cn.Chain.uniform(5, radius=4e-3), impact_velocity=v, **base)


@pytest.fixture(scope="module")
def sweep():
    """Three runs over lam sharing their physical output times."""
    return [cn.solve(small_scene(0.1 * lam), method="DOP853", rtol=1e-9) for lam in LAMS]


@pytest.fixture(scope="module")
def sweep_ds(sweep):
    return cn.to_dataset(sweep, lam=LAMS)


# --------------------------------------------------------------------------- contents
def test_dataset_layout_units_and_statistics(sweep, sweep_ds):
    ds = sweep_ds
    assert dict(ds.sizes) == {"lam": 3, "time": 21, "bead": 5, "contact": 4, "chain_bead": 5, "chain_contact": 4,
                              "material": 1}
    assert ds["displacement"].dims == ("lam", "time", "bead")
    assert ds["force"].dims == ("lam", "time", "contact")
    assert ds["energy"].dims == ("lam", "time")
    assert ds["time_phys"].dims == ("lam", "time")
    assert ds.attrs["time_mapping"] == "physical"
    np.testing.assert_array_equal(ds["time"].values, sweep[0].time)
    np.testing.assert_array_equal(ds["bead"].values, [1, 2, 3, 4, 5])
    units = {"displacement": "m", "velocity": "m s-1", "force": "N", "overlap": "m", "energy": "J",
             "time": "s", "time_phys": "s", "radius": "m", "mass": "kg", "wall_time": "s"}
    for name, u in units.items():
        assert ds[name].attrs["units"] == u, name
    for name, var in ds.variables.items():
        assert var.attrs.get("long_name"), name
        assert "since" not in var.attrs.get("units", "")
    for i, t in enumerate(sweep):
        np.testing.assert_array_equal(ds["displacement"][i].values, t.displacement)
        np.testing.assert_array_equal(ds["overlap"][i].values, t.overlap)
        for name in ("nrhs", "njac", "nsteps", "nreject", "status"):
            assert int(ds[name][i]) == getattr(t.stats, name)
        assert float(ds["wall_time"][i]) == t.stats.wall_time
        assert float(ds["energy_error"][i]) == t.energy_error < 1e-6
        assert int(ds["success"][i]) == 1 and str(ds["message"][i].values) == t.stats.message
    np.testing.assert_array_equal(ds["mass"].values, sweep[0].scene.chain.mass)
    np.testing.assert_allclose(ds["impact_velocity"].values, 0.1 * np.array(LAMS))
    # the contact force is k δ^p of the stored overlap
    ch = sweep[0].scene.chain
    np.testing.assert_allclose(ds["force"].values, ch.k[0] * np.maximum(ds["overlap"].values, 0) ** 1.5,
                               rtol=1e-12, atol=0)
    assert ds.attrs["solver_method"] == "DOP853" and ds.attrs["rtol"] == 1e-9
    assert ds.attrs["contact_exponent"] == 1.5 and ds.attrs["time_scaling_exponent"] == pytest.approx(0.2)


def test_lam_is_inferred_from_impact_velocities_and_runs_are_sorted(sweep):
    ds = cn.to_dataset([sweep[2], sweep[0], sweep[1]])
    np.testing.assert_allclose(ds["lam"].values, [0.125, 0.25, 1.0], rtol=1e-15)
    np.testing.assert_array_equal(ds["displacement"][-1].values, sweep[2].displacement)
    assert cn.to_dataset(sweep[0])["lam"].values.tolist() == [1.0]
    three = cn.solve(small_scene(0.1 * 3), method="DOP853", rtol=1e-9)  # 0.3 / 0.1 = 3.0000000000000004
    assert cn.to_dataset([sweep[0], three])["lam"].values.tolist() == [1.0, 3.0]


def test_attributes_have_netcdf_types_and_the_provenance(sweep_ds):
    ds = sweep_ds
    for a in REQUIRED_ATTRS:
        assert a in ds.attrs, a
    allowed = (str, int, float, np.integer, np.floating, np.ndarray)
    for owner, attrs in [("global", ds.attrs)] + [(n, v.attrs) for n, v in ds.variables.items()]:
        for k, v in attrs.items():
            assert isinstance(v, allowed) and not isinstance(v, (bool, np.bool_)), (owner, k, type(v))
    assert ds.attrs["Conventions"] == "CF-1.11"
    assert ds.attrs["chainode_schema_version"] == SCHEMA_VERSION
    assert ds.attrs["numpy_version"] == np.__version__ and ds.attrs["xarray_version"] == xr.__version__
    import scipy
    import sksundae

    assert ds.attrs["scipy_version"] == scipy.__version__
    assert ds.attrs["sundials_version"] == str(sksundae.SUNDIALS_VERSION)
    assert ds.attrs["chainode_version"] == cn.__version__
    assert set(provenance()) <= set(ds.attrs)
    params = json.loads(ds.attrs["scenes_json"])
    assert params["lam"] == list(LAMS) and len(params["scenes"]) == 3
    assert "params_json" not in ds.attrs and "\"radius\"" not in ds.attrs["scenes_json"]


# --------------------------------------------------------------------------- netCDF
def test_round_trip_is_identical_and_encoded_as_planned(sweep_ds, tmp_path):
    path = tmp_path / "sweep.nc"
    assert cn.save_dataset(sweep_ds, path) == path
    back = cn.load_dataset(path)
    xr.testing.assert_identical(back, sweep_ds)
    for name in back.coords:
        assert back[name].encoding.get("_FillValue") is None, name
    for name in ("nrhs", "nsteps", "status", "success"):
        assert back[name].dtype == sweep_ds[name].dtype and "_FillValue" not in back[name].encoding
    enc = back["displacement"].encoding
    assert enc["zlib"] and enc["shuffle"] and enc["fletcher32"] and enc["complevel"] == 2
    assert tuple(enc["chunksizes"][1:]) == back["displacement"].shape[1:]  # whole runs in a chunk
    assert cn.validate_dataset(path).sizes == sweep_ds.sizes
    assert cn.validate_dataset(sweep_ds) is sweep_ds


def test_float32_option_halves_the_bulk_and_keeps_seven_digits(sweep_ds, tmp_path):
    cn.save_dataset(sweep_ds, tmp_path / "d64.nc")
    cn.save_dataset(sweep_ds, tmp_path / "d32.nc", dtype="float32")
    back = cn.load_dataset(tmp_path / "d32.nc")
    for name in ("displacement", "velocity", "force", "overlap", "energy"):
        assert back[name].dtype == np.float32
        ref = sweep_ds[name].values
        err = np.max(np.abs(back[name].values - ref)) / np.max(np.abs(ref))
        assert err <= np.finfo(np.float32).eps
    for name in ("time", "time_phys", "lam", "wall_time"):
        assert back[name].dtype == np.float64
    cast = sweep_ds.copy()
    for name in ("displacement", "velocity", "force", "overlap", "energy"):
        cast[name] = cast[name].astype(np.float32)
    xr.testing.assert_identical(back, cast)
    with pytest.raises(cn.InputError, match="^dtype"):
        cn.save_dataset(sweep_ds, tmp_path / "bad.nc", dtype="float16")
    for bad in (9, -1, 1.5, True, "2"):
        with pytest.raises(cn.InputError, match=r"^complevel: .* 0 \(no compression\) to 4"):
            cn.save_dataset(sweep_ds, tmp_path / "bad.nc", complevel=bad)


def test_save_dataset_at_complevel_zero_is_uncompressed_checksummed_and_identical(sweep_ds, tmp_path):
    path = cn.save_dataset(sweep_ds, tmp_path / "plain.nc", complevel=0)
    back = cn.load_dataset(path)
    xr.testing.assert_identical(back, sweep_ds)
    enc = back["displacement"].encoding
    assert not enc.get("zlib") and not enc.get("shuffle") and enc["fletcher32"]
    assert tuple(enc["chunksizes"][1:]) == back["displacement"].shape[1:]


def test_refuses_to_overwrite_unless_asked(sweep, sweep_ds, tmp_path):
    path = tmp_path / "run.nc"
    cn.save_dataset(sweep_ds, path)
    before = path.read_bytes()
    other = cn.to_dataset(sweep[0])
    with pytest.raises(cn.InputError, match="^overwrite: .*overwrite=True"):
        cn.save_dataset(other, path)
    assert path.read_bytes() == before
    cn.save_dataset(other, path, overwrite=True)
    assert cn.load_dataset(path).sizes["lam"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_partial_file(sweep, sweep_ds, tmp_path, monkeypatch):
    path = tmp_path / "run.nc"
    cn.save_dataset(sweep_ds, path)
    before = path.read_bytes()
    real = xr.Dataset.to_netcdf
    written = []

    def to_netcdf_then_fail(self, target, *args, **kwargs):
        real(self, target, *args, **kwargs)  # the bytes reach the disk, then the write "fails"
        written.append(os.path.getsize(target))
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", to_netcdf_then_fail)
    with pytest.raises(OSError, match="simulated"):
        cn.save_dataset(cn.to_dataset(sweep[0]), path, overwrite=True)
    with pytest.raises(OSError, match="simulated"):
        cn.save_dataset(sweep_ds, tmp_path / "new.nc")
    assert len(written) == 2 and min(written) > 0
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.97])
def test_truncated_file_is_a_clear_data_error(sweep_ds, tmp_path, capfd, fraction):
    good = tmp_path / "good.nc"
    cn.save_dataset(sweep_ds, good)
    data = good.read_bytes()
    bad = tmp_path / "truncated.nc"
    bad.write_bytes(data[: int(fraction * len(data))])
    with pytest.raises(cn.DataError, match="truncated or corrupt"):
        cn.load_dataset(bad)
    with pytest.raises(cn.DataError):
        cn.validate_dataset(str(bad))
    assert "HDF5-DIAG" not in capfd.readouterr().err


def test_corrupted_data_is_a_clear_data_error(tmp_path):
    scene = small_scene(0.1, n_out=201, quantities=("displacement", "velocity"))
    traj = cn.solve(scene, method="DOP853", rtol=1e-9)
    good = tmp_path / "good.nc"
    cn.save_dataset(cn.to_dataset(traj), good, complevel=1)
    data = bytearray(good.read_bytes())
    n = len(data)
    rng = np.random.default_rng(7)
    data[n // 4: 3 * n // 4] = rng.integers(0, 256, 3 * n // 4 - n // 4, dtype=np.uint8).tobytes()
    bad = tmp_path / "corrupt.nc"
    bad.write_bytes(bytes(data))
    with pytest.raises(cn.DataError, match="corrupt"):
        cn.load_dataset(bad)


def test_foreign_files_are_refused_clearly(tmp_path):
    text = tmp_path / "notes.nc"
    text.write_text("not a netCDF file\n")
    with pytest.raises(cn.DataError, match="not a netCDF file"):
        cn.load_dataset(text)
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"t": ("x", np.arange(3.0))}).to_netcdf(foreign)
    with pytest.raises(cn.DataError, match="not a chainode dataset.*chainode_schema_version"):
        cn.load_dataset(foreign)
    with pytest.raises(cn.DataError, match="^path: no such file"):
        cn.load_dataset(tmp_path / "missing.nc")


def test_validate_names_every_problem(sweep_ds):
    broken = sweep_ds.copy(deep=True).drop_vars(["nrhs"])
    broken.attrs = {k: v for k, v in sweep_ds.attrs.items() if k != "institution"}
    broken["mass"].attrs = {"units": "kg"}
    with pytest.raises(cn.DataError) as err:
        cn.validate_dataset(broken)
    msg = str(err.value)
    assert "'nrhs'" in msg and "'institution'" in msg and "'mass' has no long_name" in msg
    old = sweep_ds.copy(deep=True)
    old.attrs = {**sweep_ds.attrs, "chainode_schema_version": "0"}
    with pytest.raises(cn.DataError, match="schema version '0'"):
        cn.validate_dataset(old)
    with pytest.raises(cn.DataError, match="_FillValue"):
        filled = sweep_ds.copy(deep=True)
        filled["time"].encoding["_FillValue"] = np.nan
        cn.validate_dataset(filled)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_cf_compliance_checker_passes(sweep_ds, tmp_path):
    """The IOOS checker's CF-1.11 suite finds nothing but its name-based guess about ``time``.

    It takes every dimension named ``time`` for a CF time axis and asks for
    ``standard_name = 'time'``, which would in turn demand calendar units
    ("s since <epoch>"). Simulation time has no epoch, so that one result is expected.
    """
    runner = pytest.importorskip("compliance_checker.runner")
    path = tmp_path / "cf.nc"
    cn.save_dataset(sweep_ds, path)
    suite = runner.CheckSuite()
    suite.load_all_available_checkers()
    nc = suite.load_dataset(str(path))
    try:
        groups, errors = suite.run_all(nc, ["cf:1.11"], skip_checks=[])["cf:1.11"]
    finally:
        nc.close()
    assert errors == {}
    failed = []
    for r in groups:
        v = r.value
        ok = (v[0] == v[1]) if isinstance(v, tuple) else bool(v)
        if not ok:
            failed.extend(r.msgs)
    assert len(groups) > 20
    assert all(m == "Coordinate variable 'time' should have standard_name='time', found: 'None'"
               for m in failed), failed


# --------------------------------------------------------------------------- time mapping
def test_scaled_time_mapping_lines_up_a_self_similar_sweep():
    """Runs sampled at t_ref / lam^(1/5) share one time coordinate, on which X/lam^(4/5) collapses."""
    chain = cn.Chain.uniform(6, radius=4e-3)
    t_ref = np.linspace(0.0, 6e-5, 31)
    trajs = []
    for lam in (1.0, 8.0):
        t = scaled_output_times(t_ref, lam)
        scene = cn.Scene(chain, impact_velocity=0.1 * lam, t_end=float(t[-1]), t_out=t,
                         quantities=("displacement",))
        trajs.append(cn.solve(scene, method="DOP853", rtol=1e-11))
    ds = cn.to_dataset(trajs)
    assert ds.attrs["time_mapping"] == "scaled"
    np.testing.assert_allclose(ds["time"].values, t_ref, rtol=1e-14, atol=1e-20)
    np.testing.assert_allclose(ds["time_phys"].sel(lam=8.0).values, t_ref / 8.0**0.2, rtol=1e-14)
    x1 = ds["displacement"].sel(lam=1.0).values
    x8 = ds["displacement"].sel(lam=8.0).values / 8.0**0.8
    assert np.max(np.abs(x8 - x1)) / np.max(np.abs(x1)) < 1e-7
    # the same runs on an index coordinate, on request
    idx = cn.to_dataset(trajs, time_coordinate="index")
    assert idx.attrs["time_mapping"] == "index" and idx["time"].values.tolist() == list(range(31))
    with pytest.raises(cn.InputError, match="^time_coordinate: 'physical'"):
        cn.to_dataset(trajs, time_coordinate="physical")


def test_unrelated_time_grids_fall_back_to_an_index(sweep, tmp_path):
    other = cn.solve(small_scene(0.3, t_end=3e-5), method="DOP853", rtol=1e-9)
    ds = cn.to_dataset([sweep[0], other])
    assert ds.attrs["time_mapping"] == "index"
    np.testing.assert_array_equal(ds["time_phys"].values[1], other.time)
    with pytest.raises(cn.InputError, match="^time_coordinate: 'scaled' is not possible"):
        cn.to_dataset([sweep[0], other], time_coordinate="scaled")
    cn.save_dataset(ds, tmp_path / "index.nc")
    xr.testing.assert_identical(cn.load_dataset(tmp_path / "index.nc"), ds)


# --------------------------------------------------------------------------- failures
def test_failed_run_is_nan_padded_and_flagged(sweep, tmp_path):
    failed = cn.solve(small_scene(0.2), method="DOP853", rtol=1e-9, raise_on_failure=False, max_num_steps=5)
    assert not failed.success
    ds = cn.to_dataset([sweep[0], failed], lam=[1.0, 2.0])
    run = ds.sel(lam=2.0)
    assert int(run["success"]) == 0 and int(run["status"]) < 0
    assert "max_num_steps" in str(run["message"].values)
    reached = run["time_phys"].values <= float(run["t_reached"])
    x = run["displacement"].values
    assert reached.any() and not reached.all()
    assert np.isfinite(x[reached]).all() and np.isnan(x[~reached]).all()
    cn.save_dataset(ds, tmp_path / "failed.nc")
    back = cn.load_dataset(tmp_path / "failed.nc")
    xr.testing.assert_identical(back, ds)
    assert np.isnan(back["displacement"].sel(lam=2.0).values[~reached]).all()


# --------------------------------------------------------------------------- record only what is asked
def test_dataset_holds_only_the_recorded_beads_and_quantities(container_scene):
    short = container_scene.with_(t_end=container_scene.t_end / 8, n_out=26)
    subset = short.with_(beads=[1, 28, 140], quantities=("displacement", "force"))
    full = cn.to_dataset(cn.solve(short.with_(quantities=ALL_QUANTITIES), method="DOP853", rtol=1e-8))
    part = cn.to_dataset(cn.solve(subset, method="DOP853", rtol=1e-8))
    assert part["bead"].values.tolist() == [1, 28, 140]
    assert part["contact"].values.tolist() == [1, 28]  # bead 140 has no right-hand contact
    assert {"displacement", "force"} <= set(part.data_vars)
    assert not {"velocity", "overlap", "energy"} & set(part.data_vars)
    assert part.attrs["quantities"] == "displacement force"
    # recording fewer beads does not change the integration
    np.testing.assert_array_equal(part["displacement"].values,
                                  full["displacement"].sel(bead=[1, 28, 140]).values)
    np.testing.assert_array_equal(part["force"].values, full["force"].sel(contact=[1, 28]).values)
    np.testing.assert_array_equal(part["radius"].values, [4e-3, 2e-3, 4e-3])
    # energy is checked over the whole chain even when it is not recorded: the same run, the same check
    np.testing.assert_array_equal(part["energy_error"].values, full["energy_error"].values)
    assert float(part["energy_error"].max()) < 1e-6


def test_a_striker_is_bead_zero_of_the_dataset(tmp_path):
    striker = cn.Striker(radius=2e-3, velocity=0.3)
    scene = cn.Scene(cn.Chain.uniform(4), striker=striker, t_end=3e-5, n_out=11, beads=[0, 1, 4],
                     quantities=("displacement", "overlap"))
    ds = cn.to_dataset(cn.solve(scene))
    assert ds["bead"].values.tolist() == [0, 1, 4] and ds["contact"].values.tolist() == [0, 1]
    np.testing.assert_array_equal(ds["radius"].values, [2e-3, 4e-3, 4e-3])
    np.testing.assert_allclose(ds["mass"].values[0], striker.mass, rtol=1e-15)
    assert ds["impact_velocity"].values.tolist() == [0.3]
    cn.save_dataset(ds, tmp_path / "striker.nc")
    assert cn.scene_from_dataset(cn.load_dataset(tmp_path / "striker.nc")).to_dict() == scene.to_dict()


def test_recorder_memory_grows_with_what_is_recorded_not_with_the_chain():
    n = 101
    sizes = {}
    for m in (50, 5000):
        scene = cn.Scene(cn.Chain.uniform(m), impact_velocity=0.1, t_end=1e-5, n_out=n, beads=[1, 2, m],
                         quantities=("displacement", "force"))
        rec = Recorder(scene)
        assert rec.velocity is None and rec.overlap is None
        assert rec.displacement.shape == (n, 3) and rec.force.shape == (n, 2)
        sizes[m] = rec.displacement.nbytes + rec.force.nbytes + rec.energy.nbytes
    assert sizes[50] == sizes[5000]


def test_a_solve_keeps_memory_for_the_recorded_beads_only():
    """What a finished solve holds grows with the recorded beads, not with the chain."""
    n_out = 1001
    kept = {}
    for m in (300, 600):
        base = cn.Scene(cn.Chain.uniform(m, radius=2e-3), impact_velocity=0.1, t_end=2e-5, n_out=n_out)
        cn.solve(base.with_(n_out=3), method="DOP853", rtol=1e-6)  # warm up (compiled kernel, imports)
        for label, scene in [("one", base.with_(beads=[1])), ("all", base)]:
            tracemalloc.start()
            try:
                traj = cn.solve(scene, method="DOP853", rtol=1e-6)
                kept[m, label] = tracemalloc.get_traced_memory()[0]
            finally:
                tracemalloc.stop()
            del traj
    for m in (300, 600):
        recorded_all = 2 * n_out * m * 8  # displacement and velocity of every bead, float64
        assert kept[m, "all"] - kept[m, "one"] >= 0.99 * recorded_all
    # doubling the chain adds per-bead parameters (a few arrays of M numbers), not M x n_out
    assert kept[600, "one"] - kept[300, "one"] < 0.1 * 2 * n_out * 300 * 8


# --------------------------------------------------------------------------- scene round trip
@pytest.mark.parametrize("method", ["RK45", "dp5"])
def test_scene_is_rebuilt_from_a_saved_file_and_resolves_to_the_same_numbers(tmp_path, method):
    chain = cn.Chain.container(4, 6, 4, right_wall="same", static_force=1e-3)
    scene = cn.Scene(chain, impact_velocity=0.05, t_end=1e-4, n_out=41, beads=[1, 5, 14],
                     quantities=("displacement", "velocity", "overlap", "energy"))
    if method not in cn.available_methods():
        pytest.skip(f"method {method} is not available")
    ds = cn.to_dataset(cn.solve(scene, method=method, rtol=1e-8))
    cn.save_dataset(ds, tmp_path / "scene.nc")
    back = cn.load_dataset(tmp_path / "scene.nc")
    rebuilt = cn.scene_from_dataset(back)
    assert rebuilt.to_dict() == scene.to_dict()
    again = cn.to_dataset(cn.solve(rebuilt, method=back.attrs["solver_method"], rtol=back.attrs["rtol"]))
    for name in ("displacement", "velocity", "overlap", "energy", "time_phys", "nrhs", "nsteps"):
        np.testing.assert_array_equal(again[name].values, back[name].values, err_msg=name)


def test_a_subset_of_runs_stays_valid(sweep_ds, tmp_path):
    part = sweep_ds.isel(lam=[0, 2])
    cn.save_dataset(part, tmp_path / "part.nc")
    back = cn.load_dataset(tmp_path / "part.nc")
    xr.testing.assert_identical(back, part)
    assert cn.scene_from_dataset(back, lam=8.0).impact_velocity == pytest.approx(0.8)
    alien = sweep_ds.assign_coords(lam=[1.0, 2.0, 5.0])
    with pytest.raises(cn.DataError, match=r"no scene for lam = \[5.0\]"):
        cn.validate_dataset(alien)


def test_scene_of_one_run_of_a_sweep(sweep_ds):
    s = cn.scene_from_dataset(sweep_ds, lam=8.0)
    assert s.impact_velocity == pytest.approx(0.8)
    with pytest.raises(cn.InputError, match="^lam: the dataset holds 3 runs"):
        cn.scene_from_dataset(sweep_ds)
    with pytest.raises(cn.InputError, match="^lam: no run at lam = 3.0"):
        cn.scene_from_dataset(sweep_ds, lam=3.0)


# --------------------------------------------------------------------------- bad input
def test_bad_input_names_the_argument(sweep):
    with pytest.raises(cn.InputError, match="^lam: expected 3"):
        cn.to_dataset(sweep, lam=[1.0, 2.0])
    with pytest.raises(cn.InputError, match="^lam: factors must be distinct"):
        cn.to_dataset(sweep, lam=[1.0, 1.0, 2.0])
    with pytest.raises(cn.InputError, match="^lam: every factor"):
        cn.to_dataset(sweep, lam=[1.0, -2.0, 3.0])
    with pytest.raises(cn.InputError, match="^trajectories: give at least one"):
        cn.to_dataset([])
    with pytest.raises(cn.InputError, match="^trajectories: item 1"):
        cn.to_dataset([sweep[0], "x"])
    fewer = cn.solve(small_scene(0.2, beads=[1, 2]), method="DOP853", rtol=1e-9)
    with pytest.raises(cn.InputError, match="^trajectories: .*recorded beads"):
        cn.to_dataset([sweep[0], fewer])
    with pytest.raises(cn.InputError, match="^attrs: attribute 'flag'"):
        cn.to_dataset(sweep[0], attrs={"flag": True})
    assert cn.to_dataset(sweep[0], attrs={"institution": "a lab"}).attrs["institution"] == "a lab"
    with pytest.raises(cn.InputError, match="^time_coordinate"):
        cn.to_dataset(sweep[0], time_coordinate="calendar")


# --------------------------------------------------------------------------- command line
def test_cli_info_and_validate(sweep_ds, tmp_path, capsys):
    path = tmp_path / "sweep.nc"
    cn.save_dataset(sweep_ds, path)
    assert main(["validate", str(path)]) == 0
    assert "valid chainode dataset" in capsys.readouterr().out
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "DOP853" in out and "lam 3, time 21, bead 5" in out
    for lam, nsteps in zip(LAMS, sweep_ds["nsteps"].values):
        assert any(line.split()[:1] == [f"{lam:g}"] and str(int(nsteps)) in line.split()
                   for line in out.splitlines())
    bad = tmp_path / "bad.nc"
    bad.write_bytes(path.read_bytes()[:500])
    assert main(["validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("chainode: error:") and "truncated or corrupt" in err
    assert "Traceback" not in err


def test_required_variables_are_all_written(sweep_ds):
    for name, dims in REQUIRED_VARIABLES.items():
        assert sweep_ds[name].dims == dims
