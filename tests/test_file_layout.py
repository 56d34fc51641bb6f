"""The file layout tools expect: per-bead/contact data as variables (a small header), old files
still read, and the CF compliance checker's exit status on every kind of file chainode writes."""

import json
import shutil
import subprocess

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode.encoding import json_text, write_netcdf

#: The one check of the IOOS checker that chainode's files fail by design: it takes every dim
#: named ``time`` for a calendar axis and asks for ``standard_name = 'time'``, which in turn
#: demands units "s since <epoch>"; simulation time has no epoch (docs/data.rst).
TIME_CHECK = "check_spatiotemporal_dims_have_coordinate_vars"


def cdl_header(path) -> str:
    """What ``ncdump -h`` prints: ``ncdump`` itself where installed, else the same CDL through netCDF4."""
    if shutil.which("ncdump"):
        return subprocess.run(["ncdump", "-h", str(path)], capture_output=True, text=True, check=True).stdout
    import netCDF4

    lines = []
    with netCDF4.Dataset(path) as nc:
        lines.append(f"netcdf {path.stem} {{\ndimensions:")
        lines += [f"\t{d} = {len(v)} ;" for d, v in nc.dimensions.items()]
        lines.append("variables:")
        for name, var in nc.variables.items():
            lines.append(f"\t{var.dtype} {name}({', '.join(var.dimensions)}) ;")
            lines += [f"\t\t{name}:{a} = {var.getncattr(a)!r} ;" for a in var.ncattrs()]
        lines.append("\n// global attributes:")
        lines += [f"\t\t:{a} = {nc.getncattr(a)!r} ;" for a in nc.ncattrs()]
    return "\n".join(lines) + "\n}\n"


@pytest.fixture(scope="module")
def big_file(tmp_path_factory):
    """3000 beads, 4 runs (a short window: the header does not depend on it)."""
    chain = cn.Chain.uniform(3000, radius=2e-3)
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=1e-6, n_out=3)
    runs = [cn.solve(scene.with_(impact_velocity=0.1 * lam), method="RK45", rtol=1e-4) for lam in (1, 2, 4, 8)]
    return cn.save_dataset(cn.to_dataset(runs), tmp_path_factory.mktemp("big") / "big.nc"), scene


def test_header_of_a_3000_bead_4_run_file_is_small(big_file):
    path, scene = big_file
    header = cdl_header(path)
    assert len(header.encode()) < 20_000, len(header)
    assert "chain_radius(chain_bead)" in header or "chain_radius" in header
    ds = cn.load_dataset(path)
    assert ds["chain_radius"].dims == ("chain_bead",) and ds.sizes["chain_bead"] == 3000
    assert ds["contact_k"].dims == ("chain_contact",) and ds["contact_k"].attrs["units"] == "N m-1.5"
    assert "params_json" not in ds.attrs and len(ds.attrs["scenes_json"]) < 4000
    # the scene comes back whole from the variables and the small attribute
    assert cn.scene_from_dataset(ds, lam=4.0).to_dict() == scene.with_(impact_velocity=0.4).to_dict()


def test_header_measure_fires_on_the_old_blob(tmp_path):
    """The same measure on a file that keeps the chain as a JSON attribute is far over the bound."""
    chain = cn.Chain.uniform(3000, radius=2e-3)
    ds = xr.Dataset({"x": ("n", np.zeros(3))}, attrs={"params_json": json_text({"chain": chain.to_dict()})})
    write_netcdf(ds, tmp_path / "blob.nc")
    assert len(cdl_header(tmp_path / "blob.nc")) > 200_000


def test_runs_with_different_chains_and_materials(tmp_path):
    # the same beads (runs of one dataset share the recorded radii and masses), other materials
    soft = cn.Material(70e9, 0.33, 7800.0, "soft steel")
    a = cn.Chain.uniform(10, radius=2e-3)
    b = cn.Chain.from_beads([2e-3] * 10, [cn.STEEL] * 5 + [soft] * 5)
    runs = [cn.solve(cn.Scene(ch, impact_velocity=0.1 * (i + 1), t_end=2e-5, n_out=5), method="RK45", rtol=1e-6)
            for i, ch in enumerate((a, b))]
    ds = cn.to_dataset(runs, lam=[1.0, 2.0])
    assert ds["chain_radius"].dims == ("lam", "chain_bead") and ds.sizes["material"] == 2
    assert sorted(ds["material_name"].values.tolist()) == ["soft steel", "steel"]
    assert ds["contact_k"].dims == ("lam", "chain_contact")
    assert ds["contact_k"].sel(lam=2.0).values[-1] < ds["contact_k"].sel(lam=1.0).values[-1]
    back = cn.load_dataset(cn.save_dataset(ds, tmp_path / "two.nc"))
    xr.testing.assert_identical(back, ds)
    for lam, run in zip((1.0, 2.0), runs):
        assert cn.scene_from_dataset(back, lam=lam).to_dict() == run.scene.to_dict()
    one = back.isel(lam=[1])                                      # a subset stays valid
    cn.validate_dataset(one)
    assert cn.scene_from_dataset(one).to_dict() == runs[1].scene.to_dict()


def test_precompression_overlap_is_a_contact_variable():
    chain = cn.Chain.uniform(4, static_force=2.0, left_wall="same")
    ds = cn.to_dataset(cn.solve(cn.Scene(chain, impact_velocity=0.1, t_end=1e-5, n_out=3), method="RK45"))
    np.testing.assert_allclose(ds["contact_delta0"].values, chain.delta0, rtol=0)
    assert (ds["contact_delta0"] > 0).all() and ds["contact_delta0"].attrs["units"] == "m"
    assert "left_wall" in json.loads(ds.attrs["scenes_json"])["scenes"][0]["chain"]


def _legacy(ds):
    """``ds`` as schema 1 wrote it: the scenes as one JSON attribute, no scene variables."""
    from chainode.encoding import read_scene_record

    old = ds.drop_vars([n for n in ds.variables if n.startswith(("chain_", "contact_", "material"))
                        or n in ("youngs_modulus", "poisson_ratio", "density")])
    old.attrs = {k: v for k, v in ds.attrs.items() if k not in ("scenes_json", "atol_kind")}
    old.attrs.update(chainode_schema_version="1", atol=float("nan"),
                     params_json=json_text(read_scene_record(ds)))
    return old


def test_old_files_with_params_json_still_read(tmp_path):
    scene = cn.Scene(cn.Chain.uniform(6, radius=2e-3), impact_velocity=0.1, t_end=3e-5, n_out=7)
    ds = cn.to_dataset([cn.solve(scene.with_(impact_velocity=0.1 * lam), method="RK45") for lam in (1, 2)])
    write_netcdf(_legacy(ds), tmp_path / "old.nc")
    old = cn.load_dataset(tmp_path / "old.nc")
    assert old.attrs["chainode_schema_version"] == "1" and "params_json" in old.attrs
    assert cn.scene_from_dataset(old, lam=2.0).to_dict() == scene.with_(impact_velocity=0.2).to_dict()
    assert "chainode dataset (schema 1" in cn.dataset.describe_dataset(old)
    broken = _legacy(ds)
    broken.attrs["params_json"] = "{not json"
    with pytest.raises(cn.DataError, match="params_json"):
        cn.validate_dataset(broken)


def test_no_nan_global_attribute(tmp_path):
    scene = cn.Scene(cn.Chain.uniform(4), impact_velocity=0.1, t_end=1e-5, n_out=3)
    default = cn.to_dataset(cn.solve(scene, method="RK45"))           # per-state atol: no attribute
    assert "atol" not in default.attrs and default.attrs["atol_kind"].startswith("per-state")
    scalar = cn.to_dataset(cn.solve(scene, method="RK45", atol=1e-12))
    assert scalar.attrs["atol"] == 1e-12 and scalar.attrs["atol_kind"] == "scalar"
    for ds in (default, scalar):
        bad = [k for k, v in ds.attrs.items() if isinstance(v, float) and not np.isfinite(v)]
        assert not bad
    broken = default.copy()
    broken.attrs["atol"] = float("nan")
    with pytest.raises(cn.DataError, match="'atol' is not finite"):
        cn.validate_dataset(broken)


# --------------------------------------------------------------------------- CF compliance
def _checker_exit_ok(path, skip=(TIME_CHECK,)):
    """What ``compliance-checker --test cf:1.11 --skip-checks ... FILE`` would exit with (True: 0)."""
    runner = pytest.importorskip("compliance_checker.runner")
    runner.CheckSuite.load_all_available_checkers()
    out = path.with_suffix(".cf.txt")
    ok, errors = runner.ComplianceChecker.run_checker(str(path), ["cf:1.11"], 0, "normal", skip_checks=list(skip),
                                                      output_filename=str(out), output_format="text")
    return bool(ok) and not errors, out.read_text()


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_compliance_checker_exit_status_on_every_kind_of_file(tmp_path):
    import chainode.benchmark as B

    scene = cn.Scene(cn.Chain.uniform(5, radius=2e-3), impact_velocity=0.2, t_end=5e-5, n_out=11,
                     quantities=("displacement", "force", "energy"))
    files = {"dataset": cn.save_dataset(cn.to_dataset(cn.solve(scene, method="RK45")), tmp_path / "run.nc")}
    spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 5e-5, "n_out": 11, "method": "RK45"},
                        grid={"lam": [1.0, 2.0]}, block_size=1)
    cn.sweep(spec, tmp_path / "sweep", workers=1, progress=False)
    files["sweep block"] = sorted((tmp_path / "sweep").glob("block_*.nc"))[0]
    files["lam dataset"] = cn.save_dataset(cn.sweeps.lam_dataset(tmp_path / "sweep"), tmp_path / "lam.nc")
    ref = B.make_reference(scene, rtol=1e-10)
    wp = B.work_precision(scene, ["RK45"], {"RK45": (1e-4,)}, repeats=1, warmup=0, reference=ref, collapse_lam=None)
    files["benchmark"] = tmp_path / "wp.nc"
    B.save_benchmark(wp, files["benchmark"])
    for kind, path in files.items():
        ok, report = _checker_exit_ok(path)
        assert ok, (kind, report)
    # that the skipped check is the documented time finding and nothing else: test_dataset.py


# --------------------------------------------------------------------------- sweep folders
@pytest.fixture(scope="module")
def grid_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("grid") / "sweep"
    spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 3e-5, "n_out": 5, "method": "RK45"},
                        grid={"lam": [1.0, 2.0, 4.0], "rtol": [1e-6, 1e-8]}, block_size=2)
    cn.sweep(spec, out, workers=1, progress=False)
    return out


def test_open_mfdataset_over_a_sweep_folder(grid_dir):
    """Plain xarray with its defaults: no radius/mass along point, no block-0-only attributes."""
    files = sorted(grid_dir.glob("block_*.nc"))
    assert len(files) == 3
    with xr.open_mfdataset(files, combine="nested", concat_dim="point", decode_times=False) as mf:
        dims = {name: mf[name].dims for name in ("radius", "mass", "displacement")}
        n_point, attrs = mf.sizes["point"], dict(mf.attrs)
        values = mf["displacement"].values                       # read before any other open (HDF5)
    assert dims == {"radius": ("bead",), "mass": ("bead",), "displacement": ("point", "time", "bead")}
    assert n_point == 6 and "block" not in attrs
    heads = []
    for f in files:
        with xr.open_dataset(f, decode_times=False) as h:
            heads.append(dict(h.attrs))
    shared = {k for k in heads[0] if all(h.get(k) == heads[0][k] for h in heads)}
    assert set(heads[0]) - shared <= {"history"}                 # only the write times differ
    np.testing.assert_array_equal(values, cn.open_sweep(grid_dir)["displacement"].values)


def test_bead_data_along_point_when_the_beads_change(tmp_path):
    spec = cn.SweepSpec(base={"chain": "container", "n_left": 1, "n_middle": 2, "n_right": 1, "t_end": 2e-5,
                              "n_out": 3, "method": "RK45"}, grid={"r_large": [4e-3, 5e-3]}, block_size=1)
    cn.sweep(spec, tmp_path / "r", workers=1, progress=False)
    ds = cn.open_sweep(tmp_path / "r")
    assert ds["radius"].dims == ("point", "bead") and ds["mass"].dims == ("point", "bead")
    np.testing.assert_allclose(ds["radius"].values[:, 0], [4e-3, 5e-3])


def test_lazy_open_sweep_and_grid_unstack(grid_dir):
    pytest.importorskip("dask")
    eager = cn.open_sweep(grid_dir)
    lazy = cn.open_sweep(grid_dir, chunks={})
    assert lazy["displacement"].chunks is not None                   # dask-backed, nothing read yet
    # the files' chunks: each block file's two points in one chunk (whole runs, far below 1 MiB)
    assert lazy["displacement"].data.chunks[0] == (2, 2, 2)
    xr.testing.assert_allclose(lazy.load(), eager)
    grid = cn.unstack_grid(lazy)
    assert grid["displacement"].dims == ("lam", "rtol", "time", "bead")
    assert dict(grid.sizes)["lam"] == 3 and dict(grid.sizes)["rtol"] == 2
    point = eager.where((eager.lam == 2.0) & (eager.rtol == 1e-8), drop=True)
    np.testing.assert_array_equal(grid["displacement"].sel(lam=2.0, rtol=1e-8).values,
                                  point["displacement"].values[0])
    with pytest.raises(cn.InputError, match="^chunks: "):
        cn.open_sweep(grid_dir, chunks={"point": "lots"})
    repeated = xr.concat([eager.isel(point=[0]), eager.isel(point=[0])], dim="point")
    with pytest.raises(cn.InputError, match="repeat the values"):
        cn.unstack_grid(repeated)
    with pytest.raises(cn.InputError, match="^ds: expected a sweep"):
        cn.unstack_grid(xr.Dataset())
