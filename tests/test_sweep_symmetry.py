"""Symmetry-aware sweeps: images are rescaled from one solve, checked, and only where the law is exact."""

import json

import numpy as np
import pytest
import xarray as xr

import chainode as cn
from chainode.cli import main
from chainode.params import PARAMETERS
from chainode.sweeps import SweepSpec, open_sweep, sweep
from chainode.sweeps import symmetry as sym

#: Six small steel beads; a physical window (the same for every lam): the representative is solved at the
#: union of the members' mapped output times.
BASE = {"chain": "uniform", "n_beads": 6, "radius": 2e-3, "t_end": 5e-5, "n_out": 11, "method": "dp5", "rtol": 1e-11}
LAMS = [1.0, 2.5, 4.0, 8.0]


def relative(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def direct_twin(spec, path):
    sweep(spec, path, workers=1, progress=False, use_symmetry=False)
    return open_sweep(path)


def test_images_are_rescaled_from_one_solve_and_agree_with_direct_solves(tmp_path):
    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=3, verify=1.0)
    r = sweep(spec, tmp_path / "sym", workers=1, progress=False)
    assert (r.computed, r.solved, r.rescaled, r.verified, r.flagged, r.symmetry) == (4, 1, 3, 3, 0, True)
    ds = open_sweep(tmp_path / "sym")
    direct = direct_twin(spec, tmp_path / "direct")
    # provenance: which point, by which factor, and that it was rescaled (no solver work of its own)
    # (the fastest point is the representative: every other window maps inside its own)
    np.testing.assert_array_equal(ds.rescaled_from, [3, 3, 3, -1])
    np.testing.assert_allclose(ds.rescale_factor, np.array(LAMS) / 8.0, rtol=1e-15)
    assert list(ds.nrhs.values[:3]) == [0, 0, 0] and int(ds.nrhs[3]) > 0
    assert all(str(m).startswith("rescaled from point 3 by lam = ") for m in ds.message.values[:3])
    assert ds.attrs["symmetry"].startswith("on:")
    assert (direct.rescaled_from == -1).all() and direct.attrs["symmetry"].startswith("off:")
    # every point records its own window and times; the rescaled data are the direct solves to the solver's error
    xr.testing.assert_equal(ds.time_phys, direct.time_phys)
    for q in ("displacement", "velocity", "energy"):
        assert relative(ds[q].values, direct[q].values) < 1e-9, q
    np.testing.assert_allclose(ds.impact_velocity, direct.impact_velocity, rtol=1e-15)
    res = ds.verify_residual.values
    assert np.isnan(res[3]) and np.all(res[:3] < 1e-9) and r.verify_residual == pytest.approx(np.max(res[:3]))
    # the rescaled points are physical runs too: their energy is the direct runs' energy
    assert (ds.success == 1).all() and (ds.suspect == 0).all()


def test_a_group_too_big_for_one_recording_is_split(tmp_path, monkeypatch):
    # room for 25 output times of the recording: each representative serves two points of the physical window
    monkeypatch.setattr(sym, "MAX_UNION_BYTES", 25 * 8 * (2 * 6 + 2))
    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=4, verify=0.0)
    r = sweep(spec, tmp_path / "split", workers=1, progress=False)
    assert (r.solved, r.rescaled) == (2, 2)
    ds, direct = open_sweep(tmp_path / "split"), direct_twin(spec, tmp_path / "direct")
    np.testing.assert_array_equal(ds.rescaled_from, [1, -1, 3, -1])
    assert relative(ds.displacement.values, direct.displacement.values) < 1e-9


def test_a_loaded_chain_off_the_similarity_line_is_solved_point_by_point(tmp_path):
    base = {**BASE, "static_force": 2.0, "right_wall": "same"}
    r = sweep(SweepSpec(base=base, grid={"lam": LAMS}, block_size=4), tmp_path / "off", workers=1, progress=False)
    assert (r.solved, r.rescaled) == (4, 0)
    assert (open_sweep(tmp_path / "off").rescaled_from == -1).all()
    # on the line (F0 scaled with lam^(2p/(p+1)), static overlaps with lam^(2/(p+1))) the points are images
    p = 1.5
    points = [{"lam": lm, "static_force": 2.0 * lm ** (2 * p / (p + 1))} for lm in LAMS]
    spec = SweepSpec(base={**BASE, "right_wall": "same"}, points=points, block_size=4, verify=0.0)
    r = sweep(spec, tmp_path / "on", workers=1, progress=False)
    assert (r.solved, r.rescaled, r.verified) == (1, 3, 0)
    on, direct = open_sweep(tmp_path / "on"), direct_twin(spec, tmp_path / "on_direct")
    assert relative(on.displacement.values, direct.displacement.values) < 1e-9
    assert relative(on.velocity.values, direct.velocity.values) < 1e-9


def test_damping_groups_only_when_its_constant_follows_its_exponent(tmp_path):
    sigma = cn.ViscoelasticHertz(damping_time=1e-6).scaling_exponent(1.5)  # -1/5: a time constant
    assert sym.SCALED_PARAMETERS["law.damping_time"].exponent(1.5) == pytest.approx(sigma)
    fixed = SweepSpec(base={**BASE, "law": {"name": "viscoelastic", "damping_time": 2e-6}}, grid={"lam": [1.0, 8.0]})
    assert sweep(fixed, tmp_path / "fixed", workers=1, progress=False).rescaled == 0
    points = [{"lam": lm, "law": {"name": "viscoelastic", "damping_time": 2e-6 * lm**sigma}} for lm in (1.0, 8.0)]
    spec = SweepSpec(base=BASE, points=points, verify=0.0)
    assert sweep(spec, tmp_path / "scaled", workers=1, progress=False).rescaled == 1
    a, b = open_sweep(tmp_path / "scaled"), direct_twin(spec, tmp_path / "scaled_direct")
    assert relative(a.velocity.values, b.velocity.values) < 1e-9
    # the energy lost is not small here: the check compares a dissipative run, not a free one
    assert float(a.energy.isel(point=1, time=-1) / a.energy.isel(point=1, time=0)) < 0.99


def test_a_wrong_grouping_is_caught_by_the_check(tmp_path, monkeypatch):
    """Class the static force as neutral (a bug): the fixed-F0 points are grouped, and the check must fire."""
    monkeypatch.setattr(sym, "NEUTRAL_PARAMETERS", sym.NEUTRAL_PARAMETERS | {"static_force"})
    monkeypatch.delitem(sym.SCALED_PARAMETERS, "static_force")
    base = {**BASE, "static_force": 5.0, "right_wall": "same", "rtol": 1e-10}
    spec = SweepSpec(base=base, grid={"lam": [1.0, 4.0, 8.0]}, block_size=3, verify=0.5)
    r = sweep(spec, tmp_path / "bad", workers=1, progress=False)
    assert (r.rescaled, r.verified, r.flagged) == (1, 1, 3)
    ds = open_sweep(tmp_path / "bad")
    assert (ds.suspect == 1).all()
    checked = int(np.flatnonzero(np.isfinite(ds.verify_residual.values))[0])
    assert checked == 0  # the farthest image of the representative (lam = 8) is the one checked
    assert float(ds.verify_residual[checked]) > sym.verify_bound(spec.point_params(0))
    assert int(ds.rescaled_from[checked]) == -1  # it keeps its direct solve
    assert str(ds.message.values[checked]).startswith("solved directly: rescaled point 0")
    assert str(ds.message.values[1]).startswith("symmetry check failed:")
    direct = direct_twin(spec, tmp_path / "direct")
    assert relative(ds.displacement.isel(point=checked).values, direct.displacement.isel(point=checked).values) == 0


def test_a_point_of_another_chain_grouped_by_mistake_is_flagged(tmp_path, monkeypatch):
    """Ignore the contact constant when grouping (a bug): the lam = 8 point, of 2 % stiffer contacts, becomes
    the others' representative, and every check must fire."""
    key_of = sym._key_of
    monkeypatch.setattr(sym, "_key_of", lambda q, *caches: key_of({**q, "k": 2.3e9}, *caches))
    points = [{"lam": 1.0, "k": 2.3e9}, {"lam": 4.0, "k": 2.3e9}, {"lam": 8.0, "k": 1.02 * 2.3e9}]
    spec = SweepSpec(base=BASE, points=points, block_size=3, verify=1.0)
    r = sweep(spec, tmp_path / "bad", workers=1, progress=False)
    assert (r.solved, r.rescaled, r.verified, r.flagged) == (3, 0, 2, 3)  # the checked points: solved directly
    ds = open_sweep(tmp_path / "bad")
    assert (ds.suspect == 1).all() and (ds.rescaled_from[:2] == -1).all()  # the checked points keep their solves
    direct = direct_twin(spec, tmp_path / "direct")
    assert relative(ds.displacement.values, direct.displacement.values) == 0
    # the disagreement is far beyond the direct solve's own rounding floor, which is measured and recorded
    assert 0 <= r.verify_floor < 1e-9 < 1e-3 < r.verify_residual
    extra = json.loads(str(ds.solver_extra.values[0]))
    assert extra["verify_threshold"] == sym.verify_bound(spec.point_params(0)) and extra["verify_floor"] < 1e-9


def test_a_true_image_on_a_chaotic_scene_is_not_flagged(tmp_path):
    """The container over 2 program time units at dp5 rtol 1e-10: two direct solves of one point one ulp of v0
    apart differ by ~1e-5 of max|x|, as much as the solver's error bar (1e5 rtol); a rescaled point differs
    from its direct solve by as much, and the check raises its threshold to the measured floor."""
    base = {"chain": "container", "v0": 0.2, "t_end": 2.0204e-3, "scale_time": True, "n_out": 201,
            "beads": [1, 20, 28, 120, 140], "method": "dp5", "rtol": 1e-10}
    spec = SweepSpec(base=base, grid={"lam": np.geomspace(1.0, 8.0, 12).tolist()}, block_size=12, verify=1.0)
    r = sweep(spec, tmp_path / "c", workers=2, progress=False)
    assert (r.solved, r.rescaled, r.verified, r.flagged) == (1, 11, 11, 0)
    assert 1e-7 < r.verify_floor < 1e-3 and r.verify_residual < sym.FLOOR_FACTOR * r.verify_floor
    ds = open_sweep(tmp_path / "c")
    assert (ds.suspect == 0).all() and (ds.rescaled_from[:11] == 11).all()
    for k in range(11):
        extra = json.loads(str(ds.solver_extra.values[k]))
        bound = sym.verify_bound(spec.point_params(k))
        assert extra["verify_threshold"] == max(bound, sym.FLOOR_FACTOR * extra["verify_floor"])
        assert float(ds.verify_residual[k]) <= extra["verify_threshold"]


def test_the_rounding_floor_of_a_check():
    q = sym.floor_params({"lam": 2.0, "v0": 0.2})
    assert q == {"lam": 2.0, "v0": float(np.nextafter(0.2, 1.0))}
    assert sym.floor_params({"lam": 2.0})["v0"] == np.nextafter(PARAMETERS["v0"].default, np.inf)
    assert sym.floor_params({"v0": 0.2}, -2)["v0"] == np.nextafter(np.nextafter(0.2, 0.0), 0.0)
    with pytest.raises(ValueError, match="ulps"):
        sym.floor_params({"v0": 0.2}, 0)
    assert sym.verify_threshold(1e-6, 3e-7) == pytest.approx(3e-6)
    assert sym.verify_threshold(1e-6, 3e-8) == 1e-6
    assert sym.verify_threshold(1e-6, float("nan")) == 1e-6
    assert sym.verify_threshold(1e-6, 3e-7, given=True) == 1e-6  # a bound the sweep gives is kept as it is


def test_an_interrupted_symmetric_sweep_resumes_to_the_same_data(tmp_path):
    spec = SweepSpec(base=BASE, grid={"lam": LAMS + [3.0, 5.0]}, block_size=2, verify=0.0)
    out = tmp_path / "s"

    def interrupt(block):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # stopped once the first block is on disk: the rest is in flight
        sweep(spec, out, workers=1, on_block=interrupt, progress=False)
    assert len(list(out.glob("block_*.nc"))) == 1
    # the group's blocks were all complete when it came back: its points went straight to the block
    # files, not to the journal, so the rest costs one more solve of the representative
    assert not list((out / ".points").glob("*.npz"))
    r = sweep(spec, out, workers=1, progress=False)
    assert r.complete and r.resumed == 2 and r.computed == 4 and r.solved <= 1
    whole = tmp_path / "whole"
    sweep(spec, whole, workers=1, progress=False)
    xr.testing.assert_identical(open_sweep(out).drop_vars("wall_time"), open_sweep(whole).drop_vars("wall_time"))
    # a second run into the finished folder checks every block (rescaled points included) and does nothing
    assert sweep(spec, out, workers=1, progress=False).resumed == spec.n_points


def test_every_parameter_is_classed_for_the_scaling_group():
    classed = sym.NEUTRAL_PARAMETERS | sym.WINDOW_PARAMETERS | set(sym.SCALED_PARAMETERS) | sym.LAW_PARAMETERS
    missing = sorted(set(PARAMETERS) - classed)
    assert not missing, (
        f"class the new parameter(s) {missing} in chainode.sweeps.symmetry (NEUTRAL_PARAMETERS if "
        "they are the same at every image, SCALED_PARAMETERS with their exponent otherwise)"
    )
    e = cn.scaling_exponents(1.5)
    assert sym.SCALED_PARAMETERS["static_force"].exponent(1.5) == pytest.approx(e.force)
    assert sym.SCALED_PARAMETERS["l0"].exponent(1.5) == pytest.approx(e.amplitude)
    assert sym.SCALED_PARAMETERS["background_damping"].exponent(3.0) == pytest.approx(0.5)  # (p-1)/(p+1)
    assert sym.SCALED_PARAMETERS["law.chi"].exponent(1.5) == pytest.approx(-1.0)
    assert sym.SCALED_PARAMETERS["law.c"].exponent(1.5) == pytest.approx(e.damping(0.0))


def test_a_custom_parameter_or_builder_is_never_grouped():
    assert isinstance(sym.symmetry_key({**BASE, "lam": 2.0}), sym._Key)
    assert "impact velocity" in sym.symmetry_key({**BASE, "lam": 0.0})
    spec = SweepSpec(base={**BASE, "tag": "x"}, grid={"lam": [1.0, 2.0]}, builder="chainode.params:scene_from_params")
    groups, alone = sym.plan_groups(spec, None, fraction=0.0)
    assert groups == [] and set(alone) == {0, 1}


def test_symmetry_settings_in_the_config_and_on_the_command_line(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    body = (
        '[base]\nchain = "uniform"\nn_beads = 4\nradius = 2e-3\nt_end = 3e-5\nn_out = 5\nmethod = "dp5"\n'
        "[grid]\nlam = [1.0, 2.0, 4.0]\n"
    )
    cfg.write_text("[sweep]\nuse_symmetry = false\nverify = 0.5\n" + body)
    spec = cn.load_sweep_config(cfg)
    assert (spec.use_symmetry, spec.verify) == (False, 0.5)
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "off"), "--workers", "1", "--quiet"]) == 0
    assert "symmetry  off: every point solved directly" in capsys.readouterr().out
    assert (
        main(
            [
                "sweep",
                str(cfg),
                "--out",
                str(tmp_path / "on"),
                "--workers",
                "1",
                "--quiet",
                "--symmetry",
                "--verify",
                "1",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "symmetry  on: 1 solved, 2 rescaled from an image's solve; 2 checked by a direct solve" in out
    main(["info", str(tmp_path / "on")])
    assert "symmetry   on: 1 solved, 2 rescaled, 2 checked" in capsys.readouterr().out
    for line, name in (
        ("use_symmetry = 1", "use_symmetry"),
        ("verify = 2.0", "verify"),
        ("verify_bound = -1.0", "verify_bound"),
        ("symmetry = true", "sweep.symmetry"),
    ):
        cfg.write_text(f"[sweep]\n{line}\n" + body)
        with pytest.raises(cn.InputError, match=rf"^{name}: "):
            cn.load_sweep_config(cfg)


def test_laws_by_contact_type_and_background_damping_follow_their_exponents():
    sigma = cn.ViscoelasticHertz(damping_time=1e-6).scaling_exponent(1.5)
    on = {
        **BASE,
        "background_damping": 0.01 * 2.0**0.2,
        "lam": 2.0,
        "contact_laws": {"bead-bead": {"name": "viscoelastic", "damping_time": 1e-6 * 2.0**sigma}},
    }
    ref = {
        **BASE,
        "background_damping": 0.01,
        "contact_laws": {"bead-bead": {"name": "viscoelastic", "damping_time": 1e-6}},
    }
    a, b = sym.symmetry_key(ref), sym.symmetry_key(on)
    assert a.exact == b.exact and sym._same_invariants(a.invariants, b.invariants)
    off = {**on, "background_damping": 0.01}  # the damping rate not scaled: no image
    assert not sym._same_invariants(a.invariants, sym.symmetry_key(off).invariants)


def test_a_given_bound_needs_no_floor_solve(tmp_path):
    """With ``verify_bound`` in the configuration the check uses it as it is: no solve one ulp away is made."""
    spec = SweepSpec(base=BASE, grid={"lam": [1.0, 2.0, 4.0]}, block_size=3, verify=1.0, verify_bound=1e-4)
    r = sweep(spec, tmp_path / "b", workers=1, progress=False)
    assert (r.solved, r.rescaled, r.verified, r.flagged) == (1, 2, 2, 0)
    assert r.verify_floor != r.verify_floor                        # NaN: not measured
    ds = open_sweep(tmp_path / "b")
    for k in range(2):
        extra = json.loads(str(ds.solver_extra.values[k]))
        assert extra["verify_floor"] is None and extra["verify_threshold"] == 1e-4


def test_a_group_whose_blocks_wait_for_other_points_reaches_the_journal(tmp_path, monkeypatch):
    # one block: two images of one another and a point of another chain, solved directly after the group
    points = [{"lam": 1.0}, {"lam": 2.0}, {"lam": 1.0, "n_beads": 5}]
    spec = SweepSpec(base=BASE, points=points, block_size=3, verify=0.0)
    out = tmp_path / "s"
    from chainode.sweeps import run

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(run, "run_block", stop)
        with pytest.raises(KeyboardInterrupt):
            sweep(spec, out, workers=1, progress=False)
    assert not list(out.glob("block_*.nc"))
    assert [p.name for p in (out / ".points").glob("*.npz")] == ["bundle_000000000.npz"]
    r = sweep(spec, out, workers=1, progress=False)
    assert (r.resumed, r.computed, r.solved) == (2, 1, 1)
    assert not (out / ".points").exists()
    whole = tmp_path / "whole"
    sweep(spec, whole, workers=1, progress=False)
    xr.testing.assert_identical(open_sweep(out).drop_vars("wall_time"), open_sweep(whole).drop_vars("wall_time"))


def _logging_write(ds, path, **kw):
    """A block write that first appends its process id to the file named by CHAINODE_TEST_WRITE_LOG
    (every attempt, a failing one too)."""
    import os

    from chainode.sweeps.store import write_block

    with open(os.environ["CHAINODE_TEST_WRITE_LOG"], "a") as f:
        f.write(f"{os.getpid()}\n")
    write_block(ds, path, **kw)


def _logged_writes(monkeypatch, log):
    """Make every block write (parent or pool worker, forked after this) log its process id to ``log``; start a
    pool for the writes of a sweep of any size."""
    from chainode.sweeps import writer

    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", 0)
    monkeypatch.setenv("CHAINODE_TEST_WRITE_LOG", str(log))
    monkeypatch.setattr(writer, "write_block", _logging_write)


def _encodings(path):
    import netCDF4

    with netCDF4.Dataset(path) as d:
        return {name: (str(v.dtype), v.dimensions, v.chunking(), v.filters(), str(getattr(v, "_FillValue", None)),
                       {a: str(v.getncattr(a)) for a in v.ncattrs()}) for name, v in d.variables.items()}


@pytest.mark.parametrize("verify, complevel", [(0.0, 0), (1.0, 2)])
def test_blocks_complete_together_are_written_by_the_pool_and_are_the_same_files(tmp_path, monkeypatch, verify,
                                                                                   complevel):
    import os

    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=1, verify=verify, complevel=complevel)
    log = tmp_path / "writers.log"
    _logged_writes(monkeypatch, log)
    pooled = sweep(spec, tmp_path / "pool", workers=2, progress=False)
    writers = [int(x) for x in log.read_text().split()]
    assert pooled.complete and pooled.rescaled == 3 and len(writers) == 4
    assert os.getpid() not in writers              # every block written by a worker of the sweep's pool
    log.unlink()
    here = sweep(spec, tmp_path / "here", workers=1, progress=False)
    assert here.complete and [int(x) for x in log.read_text().split()] == [os.getpid()] * 4
    a, b = open_sweep(tmp_path / "pool"), open_sweep(tmp_path / "here")
    xr.testing.assert_identical(a.drop_vars("wall_time"), b.drop_vars("wall_time"))
    for k in range(4):
        name = f"block_{k:06d}.nc"
        assert _encodings(tmp_path / "pool" / name) == _encodings(tmp_path / "here" / name)
        filters = _encodings(tmp_path / "pool" / name)["displacement"][3]       # at the sweep's level
        assert (filters["zlib"], filters["fletcher32"]) == (complevel > 0, True)
        assert filters["complevel"] == complevel
    assert not list((tmp_path / "pool").glob(".*.tmp")) and not (tmp_path / "pool" / ".points").exists()


def test_a_failing_write_on_the_pool_leaves_no_file_and_stops_the_sweep(tmp_path, monkeypatch):
    import os

    from chainode import encoding

    original = encoding.to_netcdf

    def failing(ds, path, enc, held):
        if ".block_000002.nc." in str(path):     # the temporary file of block 2: half written, then the disk is full
            with open(path, "wb") as f:
                f.write(b"\x89HDF\r\n\x1a\n" + bytes(1000))
            raise OSError(28, "No space left on device")
        return original(ds, path, enc, held)

    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=1, verify=0.0)
    out = tmp_path / "s"
    log = tmp_path / "writers.log"
    with monkeypatch.context() as m:
        _logged_writes(m, log)
        m.setattr(encoding, "to_netcdf", failing)
        with pytest.raises(cn.WriteError, match=r"block_000002\.nc.*No space left on device.*left as it was"):
            sweep(spec, out, workers=2, progress=False)
    writers = [int(x) for x in log.read_text().split()] if log.exists() else []
    assert writers and os.getpid() not in writers    # the failing write too was the pool's
    assert not (out / "block_000002.nc").exists()
    assert not list(out.glob(".*.tmp"))              # no partial file, no temporary file
    for p in out.glob("block_*.nc"):                 # what was written is whole
        cn.sweeps.store.read_block(p)
    r = sweep(spec, out, workers=2, progress=False)  # the next run computes the rest
    assert r.complete and r.computed + r.resumed == 4
    whole = tmp_path / "whole"
    sweep(spec, whole, workers=1, progress=False)
    xr.testing.assert_identical(open_sweep(out).drop_vars("wall_time"), open_sweep(whole).drop_vars("wall_time"))


def test_the_rescaled_points_provenance_text_is_what_json_writes_for_each():
    # member_records fills one JSON template per group; each text must be json.dumps of that member's own dict
    union = np.linspace(0.0, 1.0, 5)
    group = sym.Group(members=(7, 3, 4, 9), factors=(1.0, 1 / 3, 0.1, 2 / 7), p=1.5, union=union,
                      samples=tuple(np.arange(5) for _ in range(4)), times=tuple(union for _ in range(4)), verify=())
    stats = {"method": "dp5", "nrhs": 123, "njac": 0, "nsteps": 20, "nreject": 1, "wall_time": 0.5, "success": True,
             "status": 0, "t_reached": 1.0, "message": "ok", "solver_extra": json.dumps({"first_step": 1e-9, "z": [1]})}
    solution = {"displacement": np.ones((5, 2)), "velocity": None, "force": None, "overlap": None,
                "energy": np.ones(5), "dissipated": np.zeros(5), "radius": np.ones(2), "mass": np.ones(2),
                "impact_velocity": 0.2, "stats": stats}
    records = sym.member_records(group, solution)
    for k, m in enumerate(group.members[1:], start=1):
        want = json.dumps({"first_step": 1e-9, "z": [1], "symmetry": "rescaled", "rescaled_from": 7,
                           "rescale_factor": group.factors[k], "group_size": 4, "union_times": 5, "source_nrhs": 123},
                          sort_keys=True)
        assert records[m]["stats"]["solver_extra"] == want
        assert json.loads(records[m]["stats"]["solver_extra"])["rescale_factor"] == group.factors[k]
    assert json.loads(records[7]["stats"]["solver_extra"])["symmetry"] == "representative"


def test_a_recording_in_parts_is_the_same_recording(tmp_path):
    from chainode.sweeps import worker
    from chainode.sweeps.run import _template_layout

    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=4, verify=0.0)
    layout = _template_layout(spec)
    (g,), _ = sym.plan_groups(spec, layout, fraction=0.0)
    params = spec.point_params(g.rep)
    whole = worker.run_group(None, params, g.union, layout)
    cut = g.union.size // 3
    parts = [worker.run_group(None, params, g.union, layout, part) for part in ((0, cut), (cut, g.union.size))]
    joined = worker.join_parts(parts)
    for name in ("displacement", "velocity", "energy", "dissipated", "time_phys"):
        np.testing.assert_array_equal(joined[name], whole[name])   # the same numbers, bit for bit
    s, w = joined["stats"], whole["stats"]
    assert {k: v for k, v in s.items() if k not in ("wall_time", "solver_extra")} == {
        k: v for k, v in w.items() if k not in ("wall_time", "solver_extra")}
    extra = json.loads(s["solver_extra"])
    assert extra.pop("record_parts") == 2 and extra == json.loads(w["solver_extra"])
    assert s["wall_time"] == pytest.approx(sum(p["stats"]["wall_time"] for p in parts))
    parts[1]["stats"]["nsteps"] += 1                      # not the same integration: not joined
    assert worker.join_parts(parts) is None


def test_a_long_recording_is_made_in_parts_on_the_pool(tmp_path, monkeypatch):
    from chainode.sweeps import worker

    monkeypatch.setattr(worker, "SPLIT_MIN_TIMES", 20)    # this union has 41 times: two parts
    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=2, verify=0.0)
    assert worker.record_parts(spec.point_params(3), np.zeros(41), 2) == [(0, 20), (20, 41)]
    assert worker.record_parts({**spec.point_params(3), "method": "RK45"}, np.zeros(41), 2) is None
    assert worker.record_parts(spec.point_params(3), np.zeros(41), 1) is None
    r = sweep(spec, tmp_path / "parts", workers=2, progress=False)
    assert r.complete and (r.solved, r.rescaled) == (1, 3)
    sweep(spec, tmp_path / "one", workers=1, progress=False)
    a, b = open_sweep(tmp_path / "parts"), open_sweep(tmp_path / "one")
    rep = int(np.flatnonzero(a.rescaled_from.values == -1)[0])
    extra = json.loads(str(a.solver_extra.values[rep]))
    assert extra.pop("record_parts") == 2 and extra == json.loads(str(b.solver_extra.values[rep]))
    drop = ["wall_time", "solver_extra"]
    xr.testing.assert_identical(a.drop_vars(drop), b.drop_vars(drop))


def test_a_small_sweep_of_one_group_starts_no_pool_to_write(tmp_path, monkeypatch):
    import os

    log = tmp_path / "writers.log"
    _logged_writes(monkeypatch, log)
    from chainode.sweeps import writer

    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", 10**9)
    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=1, verify=0.0)
    r = sweep(spec, tmp_path / "s", workers=2, progress=False)
    assert r.complete and r.workers == 1                  # and it says so
    assert [int(x) for x in log.read_text().split()] == [os.getpid()] * 4


def test_a_sweep_of_one_group_starts_a_pool_from_the_threshold_of_bytes_on(tmp_path, monkeypatch):
    """The rule compares what the blocks hold with PARALLEL_MIN_BYTES: at it a pool writes them, one byte
    short of it this process does (and the result says which)."""
    from chainode.sweeps import writer
    from chainode.sweeps.run import _template_layout
    from chainode.sweeps.symmetry import bytes_per_time, recorded_bytes

    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=1, verify=0.0)
    layout = _template_layout(spec)
    held = recorded_bytes(layout, spec.n_points)
    # x and v of 6 beads, the time and the energy, at 11 output times of 4 points
    assert bytes_per_time(layout) == 8 * (2 * 6 + 2) and held == 4 * 11 * 8 * 14
    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", held)
    pooled = sweep(spec, tmp_path / "at", workers=2, progress=False)
    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", held + 1)
    here = sweep(spec, tmp_path / "below", workers=2, progress=False)
    assert (pooled.workers, here.workers) == (2, 1)
    assert pooled.complete and here.complete and (here.solved, here.rescaled) == (1, 3)
    assert sweep(spec, tmp_path / "below", workers=2, progress=False).workers == 0     # nothing left to do


def test_a_callers_frozen_heap_stays_frozen(tmp_path, monkeypatch):
    import gc

    from chainode.sweeps import writer

    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", 0)   # a pool is started (and forked) for the writes
    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=1, verify=0.0)
    assert sweep(spec, tmp_path / "a", workers=2, progress=False).complete
    assert gc.get_freeze_count() == 0                     # what the sweep froze for its fork, it unfroze
    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        assert sweep(spec, tmp_path / "b", workers=2, progress=False).complete
        # the caller's frozen objects were not unfrozen (unfreezing moves them all; a few may have died since)
        assert gc.get_freeze_count() > frozen // 2
    finally:
        gc.unfreeze()


def test_parts_are_joined_with_the_worst_contact_against_its_bound_and_failed_parts_agree():
    """The joined recording names the contact the validity check would: the largest strain
    *against its limit* over the parts, not the largest strain; parts that failed alike (NaN
    ``t_reached``) are the same integration."""
    from chainode.sweeps import worker

    def part(strain, limit, contact, t_reached=1.0):
        stats = {"method": "dp5", "backend": "compiled", "nrhs": 10, "njac": 0, "nsteps": 2, "nreject": 0,
                 "status": 0, "t_reached": t_reached, "success": True, "wall_time": 0.1, "suspect": False,
                 "energy_error": 1e-9,
                 "solver_extra": json.dumps({"max_strain": strain, "strain_limit": limit,
                                             "strain_contact": contact, "strain_basis": "law"})}
        arrays = {n: np.zeros((3, 2)) for n in ("displacement", "velocity")}
        return {**arrays, "force": None, "overlap": None, "energy": np.zeros(3), "dissipated": None,
                "time_phys": np.zeros(3), "radius": np.ones(2), "mass": np.ones(2), "impact_velocity": 0.2,
                "stats": stats}

    loose, tight = part(0.05, 0.5, "left wall"), part(0.02, 0.03, "contact 7")   # 0.1 vs 0.67 of the bound
    extra = json.loads(worker.join_parts([loose, tight])["stats"]["solver_extra"])
    assert (extra["strain_contact"], extra["max_strain"], extra["strain_limit"]) == ("contact 7", 0.02, 0.03)
    extra = json.loads(worker.join_parts([tight, loose])["stats"]["solver_extra"])
    assert extra["strain_contact"] == "contact 7"
    failed = [part(0.01, 0.1, "contact 1", t_reached=float("nan")) for _ in range(2)]
    assert worker.join_parts(failed) is not None
    assert worker.join_parts([failed[0], part(0.01, 0.1, "contact 1")]) is None


def test_parts_that_cannot_be_joined_are_recorded_again_in_one_solve(tmp_path, monkeypatch):
    from chainode.sweeps import run, worker

    monkeypatch.setattr(worker, "SPLIT_MIN_TIMES", 20)
    monkeypatch.setattr(run, "join_parts", lambda parts: None)      # as if the parts were not one integration
    spec = SweepSpec(base=BASE, grid={"lam": LAMS}, block_size=2, verify=0.0)
    r = sweep(spec, tmp_path / "parts", workers=2, progress=False)
    assert r.complete and (r.solved, r.rescaled) == (1, 3)
    sweep(spec, tmp_path / "one", workers=1, progress=False)
    a, b = open_sweep(tmp_path / "parts"), open_sweep(tmp_path / "one")
    drop = ["wall_time"]
    xr.testing.assert_identical(a.drop_vars(drop), b.drop_vars(drop))


def _solution(group, n_beads=2, success=True):
    """A representative's record at every time of ``group``'s union: distinct numbers at each time."""
    n = group.union.size
    rng = np.random.default_rng(7)
    stats = {"method": "dp5", "nrhs": 99, "njac": 0, "nsteps": 9, "nreject": 0, "wall_time": 0.1, "success": success,
             "status": 0, "t_reached": float(group.union[-1]), "message": "ok", "solver_extra": "{}"}
    return {"displacement": rng.normal(size=(n, n_beads)), "velocity": rng.normal(size=(n, n_beads)), "force": None,
            "overlap": None, "energy": rng.normal(size=n), "dissipated": np.zeros(n), "time_phys": group.union.copy(),
            "radius": np.ones(n_beads), "mass": np.ones(n_beads), "impact_velocity": 0.2, "stats": stats}


def test_a_part_of_a_group_makes_the_records_of_the_whole_group():
    import pickle

    # one physical window: the members sample different times of a long union; a part keeps only those it samples
    from chainode.sweeps.run import _template_layout

    spec = SweepSpec(base=BASE, grid={"lam": [1.0, 1.3, 2.0, 3.1, 5.0, 8.0]}, block_size=2, verify=0.0)
    (g,), _ = sym.plan_groups(spec, _template_layout(spec), fraction=0.0)
    solution = _solution(g)
    whole = sym.member_records(g, solution)
    for ks in ([0, 1], [2, 5], [3], [1, 2, 3, 4, 5]):
        part = sym.group_part(g, solution, ks)
        kept = part.solution["displacement"].shape[0]
        assert kept == np.unique(np.concatenate([g.samples[k] for k in ks])).size < g.union.size
        records = pickle.loads(pickle.dumps(part)).records()     # as a worker receives it
        assert sorted(records) == sorted(g.members[k] for k in ks)
        for m, rec in records.items():
            want = whole[m]
            got, wanted = dict(rec["stats"]), dict(want["stats"])
            assert np.isnan(got.pop("verify_residual")) and np.isnan(wanted.pop("verify_residual"))
            assert got == wanted
            for name in ("displacement", "velocity", "energy", "dissipated", "time_phys", "radius", "mass"):
                assert rec[name].tobytes() == want[name].tobytes(), name
            assert rec["force"] is None and rec["impact_velocity"] == want["impact_velocity"]


def test_the_pool_is_handed_the_representative_not_the_blocks_arrays(tmp_path, monkeypatch):
    # blocks complete together: each worker is handed its block's rescaled points as the representative's solution
    # at the times they sample (here the union itself), not the records, and rescales them itself
    import pickle

    from chainode.sweeps import writer
    from chainode.sweeps.run import _template_layout

    handed = []
    original = writer.BlockWriter.write

    def spy(self, block, ds, path, *, parallel):
        if self.pool is not None and parallel:
            handed.append((block, ds, len(pickle.dumps(ds))))
        return original(self, block, ds, path, parallel=parallel)

    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", 0)
    monkeypatch.setattr(writer.BlockWriter, "write", spy)
    spec = SweepSpec(base={**BASE, "scale_time": True, "n_out": 401}, grid={"lam": np.geomspace(1, 8, 40).tolist()},
                     block_size=10, verify=0.0)
    r = sweep(spec, tmp_path / "pool", workers=2, progress=False)
    assert r.complete and (r.solved, r.rescaled, r.failed) == (1, 39, 0)
    assert sorted(b for b, _, _ in handed) == [0, 1, 2, 3]
    (group,), _ = sym.plan_groups(spec, _template_layout(spec), fraction=0.0)
    shape = (spec.base["n_out"], spec.base["n_beads"])          # every bead recorded, at every output time
    for b, content, size in handed:
        points = list(spec.block_points(b))
        block_bytes = 2 * len(points) * shape[0] * shape[1] * 8     # the block's displacements and velocities
        assert isinstance(content, writer.BlockContent) and size < block_bytes / 2
        rescaled = [m for part in content.parts for m in part.members]
        assert sorted(rescaled + list(content.ready)) == points
        assert all(part.solution["displacement"].shape == shape for part in content.parts)
        # only the representative's own record is made in the parent
        assert set(content.ready) == ({group.rep} if group.rep in points else set())
    sweep(spec, tmp_path / "here", workers=1, progress=False)
    a, b = open_sweep(tmp_path / "pool"), open_sweep(tmp_path / "here")
    xr.testing.assert_identical(a.drop_vars("wall_time"), b.drop_vars("wall_time"))


def test_a_wrong_grouping_on_the_pool_flags_the_points_its_workers_would_rescale(tmp_path, monkeypatch):
    """As test_a_wrong_grouping_is_caught_by_the_check, with blocks complete together written by the pool."""
    from chainode.sweeps import writer

    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", 0)
    monkeypatch.setattr(sym, "NEUTRAL_PARAMETERS", sym.NEUTRAL_PARAMETERS | {"static_force"})
    monkeypatch.delitem(sym.SCALED_PARAMETERS, "static_force")
    base = {**BASE, "static_force": 5.0, "right_wall": "same", "rtol": 1e-10}
    spec = SweepSpec(base=base, grid={"lam": [1.0, 2.0, 4.0, 8.0]}, block_size=1, verify=0.3)
    r = sweep(spec, tmp_path / "bad", workers=2, progress=False)
    assert (r.rescaled, r.verified, r.flagged) == (2, 1, 4)
    ds = open_sweep(tmp_path / "bad")
    assert (ds.suspect == 1).all()
    assert all(str(m).startswith(("symmetry check failed:", "solved directly:")) for m in ds.message.values)


def test_planning_resolves_each_point_as_resolve_params_does():
    from chainode.params import resolve_params

    points = [{"lam": 1.0}, {"lam": 2.0, "static_force": 1.0}, {"lam": -1.0}, {"lam": 2.0, "l0": 1e-7},
              {"lam": 3.0, "n_beads": 5}, {"lam": 2.0, "static_force": 1.0, "l0": 1e-7}, {"lam": 2.0, "gap": 1e-6}]
    spec = SweepSpec(base=BASE, points=points, verify=0.0)
    resolved = sym._resolved(spec)
    for i, q in enumerate(resolved):
        try:
            want = resolve_params(spec.point_params(i))
        except cn.InputError as e:
            assert q == f"its parameters do not resolve ({e})"
        else:
            assert q == want and list(q) == list(want)
    assert isinstance(resolved[5], str) and "l0" in resolved[5]       # static_force and l0 together
    bad_base = SweepSpec(base={**BASE, "rtol": 1e-11}, points=[{"lam": 1.0}, {"lam": 2.0}], verify=0.0)
    object.__setattr__(bad_base, "base", {**bad_base.base, "n_beads": 0})       # a base no point resolves with
    assert all(isinstance(q, str) and "n_beads" in q for q in sym._resolved(bad_base))


def test_resolve_params_copies_its_list_and_table_defaults_and_the_plan_shares_them():
    """Every caller of resolve_params gets lists and tables of its own (it may change them); the plan's
    resolution, which only reads its points, shares one object per default between them."""
    from chainode.params import PARAMETERS, resolve_params

    mutable = [k for k, p in PARAMETERS.items() if isinstance(p.default, (list, dict)) and not p.chains]
    assert {"quantities", "options"} <= set(mutable)
    a, b = resolve_params({}), resolve_params({})
    for k in mutable:
        assert a[k] == PARAMETERS[k].default and a[k] is not b[k] and a[k] is not PARAMETERS[k].default
    a["quantities"].append("force")
    a["options"]["first_step"] = 1e-9
    assert resolve_params({})["quantities"] == PARAMETERS["quantities"].default == b["quantities"]
    assert "first_step" not in resolve_params({})["options"] and "first_step" not in PARAMETERS["options"].default
    spec = SweepSpec(base=BASE, points=[{"lam": 1.0}, {"lam": 2.0}, {"lam": 4.0}], verify=0.0)
    q = sym._resolved(spec)
    assert all(q[i][k] is q[0][k] for i in (1, 2) for k in mutable)
    assert [x == resolve_params(spec.point_params(i)) for i, x in enumerate(q)] == [True] * 3


def test_planning_makes_each_points_output_times_as_its_scene_does():
    from chainode.params import resolve_params, scene_from_params
    from chainode.sweeps.run import _template_layout

    lams = np.geomspace(1.0, 8.0, 17).tolist()
    spec = SweepSpec(base={**BASE, "scale_time": True}, points=[{"lam": x} for x in lams] + [
        {"lam": 2.0, "scale_time": False}, {"lam": 2.0, "n_out": 5}, {"lam": 2.0, "t_end": 1e-5}], verify=0.0)
    layout = _template_layout(spec)
    qs = [resolve_params(spec.point_params(i)) for i in range(spec.n_points)]
    times = sym._points_times(qs + [None], layout)
    assert times[-1] is None and times[-2] is None and times[-3] is None   # other windows: no image of the first
    assert times[-4] is not None                     # one window for all: its times are the first point's
    for i, t in enumerate(times[:-3]):
        assert t.tobytes() == np.asarray(scene_from_params(spec.point_params(i)).times, dtype=float).tobytes()


def test_the_union_of_times_of_one_clock_is_the_union_sorted_and_merged():
    # members that record the same times of the lam = 1 clock (scale_time): each column merges into one time
    rng = np.random.default_rng(3)
    t = np.linspace(1e-6, 2e-4, 201)
    factors = np.geomspace(1.0, 8.0, 50) ** 0.2
    aligned = [1e-6 + f * ((1e-6 + (t - 1e-6) / f) - 1e-6) for f in factors]   # the mapping and back: rounding
    spread = float(max(np.max(np.abs(m - t)) for m in aligned))
    assert 0 < spread < 1e-13 * 2e-4                       # not all equal, all within the merge
    far = [t + 1e-9 * rng.normal(size=t.size) for _ in range(5)]               # columns that do not merge
    one = [t[:1] + 1e-20 * k for k in range(4)]                                  # a single time
    for mapped in (aligned, far, one, aligned[:2] + [aligned[2][::-1]]):
        union, samples = sym._union(mapped)
        want_union, want_samples = sym._sorted_union(mapped)
        assert union.tobytes() == want_union.tobytes()
        assert len(samples) == len(want_samples) and all(
            np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(samples, want_samples))
    assert sym._aligned_union(np.stack(aligned)) is not None and sym._aligned_union(np.stack(far)) is None


def test_what_a_block_write_needs_is_loaded_once_per_process(monkeypatch):
    from chainode import encoding
    from chainode.sweeps import writer

    calls = []
    original = encoding.write_netcdf
    monkeypatch.setattr(encoding, "write_netcdf", lambda ds, path, **kw: calls.append(path) or original(ds, path, **kw))
    monkeypatch.setattr(writer, "_LOADED", [])
    writer.load_write_modules()
    writer.load_write_modules()
    assert len(calls) == 1 and writer._LOADED == [True]


def test_the_pools_block_tasks_do_not_carry_the_sweeps_spec(tmp_path, monkeypatch):
    # the spec and its configuration text reach each worker once, when it starts: a block's task names them,
    # so it does not grow with the sweep's points (an explicit list of points here: the spec grows with it)
    import pickle
    from concurrent.futures import ProcessPoolExecutor

    from chainode.encoding import read_netcdf
    from chainode.sweeps import writer
    from chainode.sweeps.store import sweep_text

    handed = []
    original = ProcessPoolExecutor.submit

    def spy(self, fn, /, *args, **kwargs):
        if fn is writer.write_content:
            handed.append((args[0], len(pickle.dumps(args[0]))))
        return original(self, fn, *args, **kwargs)

    monkeypatch.setattr(writer, "PARALLEL_MIN_BYTES", 0)
    monkeypatch.setattr(ProcessPoolExecutor, "submit", spy)
    sizes = {}
    for n in (300, 1200):
        handed.clear()
        lams = np.geomspace(1, 8, n)
        spec = SweepSpec(base=BASE, points=[{"lam": float(v)} for v in lams], block_size=100, verify=0.0)
        r = sweep(spec, tmp_path / f"pool{n}", workers=2, progress=False)
        assert r.complete and (r.solved, r.rescaled) == (1, n - 1)
        assert len(handed) >= 2
        for content, _ in handed:
            assert content.spec is None and content.sweep_json is None and content.shared
            block = read_netcdf(tmp_path / f"pool{n}" / f"block_{content.block:06d}.nc")
            assert block.attrs["sweep_json"] == sweep_text(spec)     # the workers wrote the sweep's own text
        np.testing.assert_array_equal(open_sweep(tmp_path / f"pool{n}")["lam"].values, lams)
        sizes[n] = (max(size for _, size in handed), len(pickle.dumps(spec)) + len(sweep_text(spec)))
    (task_small, spec_small), (task_big, spec_big) = sizes[300], sizes[1200]
    assert spec_big - spec_small > 900 * 20              # the spec grows by tens of bytes a point ...
    assert task_big - task_small < (spec_big - spec_small) / 10    # ... a block's task does not


def test_the_command_line_says_when_a_sweep_ran_in_this_process(tmp_path, capsys):
    cfg = tmp_path / "lam.toml"
    cfg.write_text('[sweep]\nblock_size = 2\nverify = 0.0\n[base]\nchain = "uniform"\nn_beads = 6\nradius = 2e-3\n'
                   't_end = 5e-5\nn_out = 11\nmethod = "dp5"\nrtol = 1e-11\n[grid]\nlam = [1.0, 2.5, 4.0, 8.0]\n',
                   encoding="utf-8")
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "a"), "--workers", "2"]) == 0
    assert "computed 4 points (0 failed), 0 already done" in (out := capsys.readouterr().out)
    assert "in this process (one task with little to write: no pool started)" in out
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "b"), "--workers", "1"]) == 0   # as asked: no note
    assert "no pool started" not in capsys.readouterr().out
