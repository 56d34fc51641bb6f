"""Self-similarity: exponents, the collapse of λ-runs, exponent fits and how loading breaks them."""

import math

import numpy as np
import pytest

import chainode as cn

T2 = cn.PROGRAM_UNITS.to_si(2.0, "time")
P_LIST = (1.25, 1.5, 2.0, 2.5, 3.0)
#: Overlap at which a power-law contact of exponent p carries the force of the 4 mm Hertz contact, m.
DELTA_REF = 1e-6


def k_for(p):
    """Contact constant (N m-p) of a p-law contact with physically sized overlaps."""
    return cn.hertz_constant(4e-3, 4e-3, cn.STEEL) * DELTA_REF ** (1.5 - p)


def uniform_scene(p, n_out=1001, n_beads=30, **chain_kw):
    """A uniform chain struck at 0.2 m/s, watched until shortly after the wave reaches its end."""
    chain = cn.Chain.uniform(n_beads, p=p, k=k_for(p), **chain_kw)
    pre = cn.solve(cn.Scene(chain, impact_velocity=0.2, t_end=5e-3, n_out=2001), method="RK45", rtol=1e-6)
    t_arrive = pre.arrival_time(n_beads)
    assert math.isfinite(t_arrive)
    return cn.Scene(chain, impact_velocity=0.2, t_end=1.2 * t_arrive, n_out=n_out)


# ----------------------------------------------------------------------------- exponents
@pytest.mark.parametrize("p", P_LIST)
def test_exponents_solve_the_scaling_conditions(p):
    e = cn.scaling_exponents(p)
    # X = α Y(β t) keeps m ẍ = k δ^p if α β² = α^p, and the initial velocity is α β = λ
    assert e.amplitude + 2 * e.time == pytest.approx(p * e.amplitude, abs=1e-15)
    assert e.amplitude + e.time == pytest.approx(1.0, abs=1e-15)
    assert e.velocity == pytest.approx(1.0, abs=1e-15)
    assert e.force == pytest.approx(2 * p / (p + 1), abs=1e-15)
    f = e.factors(8.0)
    assert f["amplitude"] * f["time"] ** 2 == pytest.approx(f["amplitude"] ** p, rel=1e-13)


def test_hertz_factors_at_lambda_8():
    f = cn.scaling_exponents(1.5).factors(8.0)
    assert f["amplitude"] == pytest.approx(8 ** 0.8, rel=1e-15)
    assert round(f["amplitude"], 5) == 5.27803 and round(f["time"], 5) == 1.51572


def test_chain_exponent_refuses_mixed_exponents():
    chain = cn.Chain.from_beads([4e-3] * 4, cn.STEEL, p=[1.5, 2.0, 1.5], k=[1e10, 1e13, 1e10])
    with pytest.raises(cn.InputError, match=r"^chain: self-similarity needs one contact exponent"):
        cn.chain_exponent(chain)
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=1e-4)
    with pytest.raises(cn.InputError, match=r"^chain:"):
        cn.lambda_sweep(scene, (1, 2))
    wall = cn.Chain.uniform(3, p=2.0, k=1e13, right_wall=cn.Wall(1e10, 1.5))
    with pytest.raises(cn.InputError, match=r"^chain:.*\[1\.5, 2\.0\]"):
        cn.chain_exponent(wall)
    assert cn.chain_exponent(cn.Chain.container(right_wall="same")) == 1.5


def test_bad_inputs_name_the_argument():
    scene = cn.Scene(cn.Chain.uniform(3), impact_velocity=0.1, t_end=1e-4, n_out=11)
    with pytest.raises(cn.InputError, match=r"^lam:"):
        cn.scaled_scene(scene, -2.0)
    with pytest.raises(cn.InputError, match=r"^lams: the velocity factors must be distinct"):
        cn.lambda_sweep(scene, (1, 1))
    with pytest.raises(cn.InputError, match=r"^atol: expected 'fixed', 'scaled'"):
        cn.lambda_sweep(scene, (1, 2), atol="loose")
    with pytest.raises(cn.InputError, match=r"^p:"):
        cn.scaling_exponents(0.5)


# ----------------------------------------------------------------------------- λ-scenes
def test_scaled_scene_maps_times_and_loading():
    chain = cn.Chain.container(right_wall="same", static_force=1e-3)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=T2, n_out=51)
    lam = 8.0
    e = cn.scaling_exponents(1.5)
    s = cn.scaled_scene(scene, lam)
    assert s.impact_velocity == pytest.approx(1.6, rel=1e-15)
    np.testing.assert_allclose(s.times * lam**e.time, scene.times, rtol=1e-14, atol=0)
    assert s.chain.static_force == chain.static_force          # kept: the law breaks
    s2 = cn.scaled_scene(scene, lam, scale_precompression=True)
    np.testing.assert_allclose(s2.chain.delta0, chain.delta0 * lam**e.amplitude, rtol=1e-13)
    assert s2.chain.wall_delta0("right") == pytest.approx(chain.wall_delta0("right") * lam**e.amplitude,
                                                          rel=1e-13)


def test_collapse_needs_the_scaled_grid():
    scene = cn.Scene(cn.Chain.uniform(5), impact_velocity=0.2, t_end=2e-4, n_out=21)
    runs = [(lam, cn.solve(scene.with_(impact_velocity=0.2 * lam), method="RK45", rtol=1e-8)) for lam in (1, 2)]
    with pytest.raises(cn.InputError, match=r"^sweep: the run at λ = 2 is not sampled"):
        cn.collapse_residual(runs)


# ----------------------------------------------------------------------------- the container
@pytest.fixture(scope="module")
def container_sweep():
    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201)
    return cn.lambda_sweep(scene, (1.0, 6.0, 8.0), method="RK45", rtol=1e-13)


def test_unloaded_container_collapses(container_sweep):
    """Acceptance: the rescaled 1.2 and 1.6 m/s runs lie on the 0.2 m/s run to 1e-7 of max |x|."""
    res = cn.collapse_residual(container_sweep, arrivals=False)
    assert res.max <= 1e-7, str(res)
    assert res.per_lam_max[0] == 0.0 and res.per_lam_max[1] > 0 and res.per_lam_max[2] > 0
    assert res.per_bead_max.shape == (140,) and np.nanmax(res.per_bead_max) == pytest.approx(res.max)
    assert 0 < res.rms < res.max
    # the comparison is not blind: the λ-runs themselves are far from the reference
    ref, run8 = container_sweep.runs[0], container_sweep.runs[2]
    assert np.max(np.abs(run8.displacement - ref.displacement)) / res.scale > 1.0


def test_rescaled_run_matches_reference_velocity_and_energy(container_sweep):
    ref, run8 = container_sweep.runs[0], container_sweep.runs[2]
    up = cn.rescale(ref, 8.0)                       # the 1.6 m/s run predicted from the 0.2 m/s one
    assert np.max(np.abs(up.displacement - run8.displacement)) < 1e-7 * np.max(np.abs(run8.displacement))
    y = cn.rescale(run8, 1 / 8.0)                   # and the 1.6 m/s run mapped back
    np.testing.assert_allclose(y.time, ref.time, rtol=1e-13, atol=1e-20)
    vmax = np.max(np.abs(ref.velocity))
    assert np.max(np.abs(y.velocity - ref.velocity)) / vmax < 1e-6
    np.testing.assert_allclose(y.energy, ref.energy, rtol=1e-8)
    assert cn.collapse_residual(container_sweep, quantity="velocity", arrivals=False).max < 1e-6


def test_loaded_container_breaks_the_collapse():
    """The paper's l0 = 1e-4 read in mm (100 nm) breaks the collapse; scaling δ0 with λ restores it."""
    chain = cn.Chain.container(right_wall="same")
    F0 = chain.static_force_for_overlap(1e-7, contact=1)
    loaded = cn.Scene(chain.with_static_force(F0), impact_velocity=0.2, t_end=T2, n_out=201)
    broken = cn.collapse_residual(cn.lambda_sweep(loaded, (1.0, 8.0), rtol=1e-10), arrivals=False)
    assert broken.max > 1e-2, str(broken)
    restored = cn.collapse_residual(cn.lambda_sweep(loaded, (1.0, 8.0), rtol=1e-10, scale_precompression=True),
                                    arrivals=False)
    assert restored.max < 1e-5 < broken.max / 1e3, str(restored)


def test_loading_curve_rises_monotonically():
    """Collapse residual against δ0/δ_dyn over four decades: the more loading, the worse."""
    base = uniform_scene(1.5, n_out=201, right_wall="same")
    ratios, residuals = [], []
    for target in np.logspace(-4, 0, 5):
        # δ_dyn of contact 1 at 0.2 m/s: the two-body collision overlap
        c = cn.two_body_collision(base.chain.mass[0], base.chain.mass[1], base.chain.k[0], 1.5, 0.2)
        F0 = base.chain.static_force_for_overlap(target * c["delta_max"], contact=1)
        scene = base.with_(chain=base.chain.with_static_force(F0))
        ratios.append(cn.loading_ratio(scene.chain, 0.2))
        residuals.append(cn.collapse_residual(cn.lambda_sweep(scene, (1.0, 8.0), rtol=1e-10), arrivals=False).max)
    np.testing.assert_allclose(ratios, np.logspace(-4, 0, 5), rtol=1e-12)
    assert np.all(np.diff(residuals) > 0), residuals
    assert residuals[0] > 1e3 * 1e-9  # far above the solver floor at rtol 1e-10


# ----------------------------------------------------------------------------- exponent fits
@pytest.mark.parametrize("p", P_LIST)
def test_fitted_exponents_match_theory(p):
    """Acceptance: both exponents within 1e-5 of theory, fitted from runs on unrelated grids.

    Every run covers the same physical window on its own number of samples, so no
    sample maps onto another and the fit cannot lean on the theory's sampling.
    """
    scene = uniform_scene(p, n_out=1501)
    runs = []
    for i, lam in enumerate((1.0, 2.0, 4.0, 8.0)):
        s = scene.with_(impact_velocity=0.2 * lam, n_out=1501 + 37 * i)
        runs.append((lam, cn.solve(s, method="RK45", rtol=1e-12)))
    fit = cn.fit_exponents(runs)
    e = cn.scaling_exponents(p)
    assert fit.amplitude_theory == e.amplitude and fit.time_theory == e.time
    assert abs(fit.amplitude - e.amplitude) < 1e-5, str(fit)
    assert abs(fit.time - e.time) < 1e-5, str(fit)
    # what is achieved (RK45 at rtol 1e-12): ~1e-9 or better for every p, and error bars as small
    assert abs(fit.amplitude - e.amplitude) < 1e-8 and abs(fit.time - e.time) < 1e-8, str(fit)
    for err in (fit.amplitude_stderr, fit.time_stderr, fit.amplitude_loo, fit.time_loo):
        assert 0 < err < 1e-8, str(fit)
    assert fit.interpolation_error < 1e-6


def test_fit_sees_broken_scaling():
    """Under heavy loading the fitted exponents leave the Hertz values towards the linear (1, 0)."""
    base = uniform_scene(1.5, n_out=801, right_wall="same")
    c = cn.two_body_collision(base.chain.mass[0], base.chain.mass[1], base.chain.k[0], 1.5, 0.2)
    F0 = base.chain.static_force_for_overlap(3.0 * c["delta_max"], contact=1)
    sweep = cn.lambda_sweep(base.with_(chain=base.chain.with_static_force(F0)), (1.0, 1.5, 2.0), rtol=1e-10)
    fit = cn.fit_exponents(sweep)
    assert fit.amplitude > 0.8 + 0.02 and fit.time < 0.2 - 0.02, str(fit)


# ----------------------------------------------------------------------------- datasets
def test_collapse_from_a_saved_dataset_matches_the_sweep(tmp_path):
    """A sweep with a late impact (t_start > 0) survives to_dataset, netCDF and rescale_dataset."""
    scene = cn.Scene(cn.Chain.uniform(12), impact_velocity=0.2, t_start=3e-5, t_end=3e-5 + 2e-4, n_out=101)
    sweep = cn.lambda_sweep(scene, (1.0, 3.0, 8.0), method="dp5", rtol=1e-10)
    direct = cn.collapse_residual(sweep)
    ds = cn.to_dataset(list(sweep.runs), lam=list(sweep.lams))
    assert ds.attrs["time_mapping"] == "scaled"
    path = cn.save_dataset(ds, tmp_path / "sweep.nc")
    loaded = cn.load_dataset(path)
    from_file = cn.collapse_residual(loaded)
    assert from_file.max == pytest.approx(direct.max, rel=1e-12)
    # the arrival times are located again from the file's record of the scenes and the solver
    assert np.isfinite(direct.arrival_shift[:, 1:]).all() and direct.arrival_shift_max < 1e-6
    np.testing.assert_allclose(from_file.arrival_time, direct.arrival_time, rtol=1e-12)
    assert np.all(direct.arrival_time[1:] > scene.t_start) and direct.arrival_time[0] == scene.t_start
    np.testing.assert_allclose(from_file.per_bead_rms, direct.per_bead_rms, rtol=1e-12)
    rs = cn.rescale_dataset(loaded)
    e = cn.scaling_exponents(1.5)
    np.testing.assert_allclose(rs.displacement.sel(lam=8.0), loaded.displacement.sel(lam=8.0) / 8.0**e.amplitude,
                               rtol=1e-15)
    # rescaled clocks agree: every run's time_phys maps onto the reference's
    np.testing.assert_allclose(rs.time_phys.sel(lam=8.0), rs.time_phys.sel(lam=1.0), rtol=1e-13)
    assert rs.attrs["rescaled"] == 1 and rs.attrs["scaling_p"] == 1.5


# ----------------------------------------------------------------------------- collapse metrics of the wave
@pytest.fixture(scope="module")
def container_collapses():
    """The container with a right wall, unloaded and at the paper's l0 = 1 nm, λ = 1 and 8 (dp5, rtol 1e-10)."""
    chain = cn.Chain.container(right_wall="same")
    out = {}
    for name, c in (("unloaded", chain),
                    ("1nm", chain.with_static_force(chain.static_force_for_overlap(1e-9, contact=1)))):
        scene = cn.Scene(c, impact_velocity=0.2, t_end=T2, n_out=201)
        out[name] = cn.collapse_residual(cn.lambda_sweep(scene, (1.0, 8.0), method="dp5", rtol=1e-10))
    return out


def test_wave_metrics_stay_quiet_when_the_law_holds(container_collapses):
    res = container_collapses["unloaded"]
    assert set(res.quantities) == {"displacement", "velocity"}
    # the first traverse (before the container amplifies errors) collapses to the solver's accuracy
    for q in res.quantities:
        for norm in ("global", "bead"):
            assert res.measure(q, norm, "first_traverse") < 1e-5, str(res)
    assert res.arrival_shift_max < 1e-6, str(res)
    # the first traverse ends when the reference wave reaches bead 140, at ~1.36 program units
    t_split = cn.PROGRAM_UNITS.from_si(res.split_time - 0.0, "time")
    assert 1.2 < t_split < 1.5
    assert res.data["velocity_residual"].dims == ("norm", "window", "lam", "bead")
    assert float(res.data["velocity_residual"].sel(norm="global", window="all", lam=1.0).max()) == 0.0


def test_wave_metrics_fire_where_the_drift_norm_hides_the_break(container_collapses):
    """l0 = 1 nm: displacement over max |x| reads a few per cent; the wave itself is ~10 % off."""
    res = container_collapses["1nm"]
    disp = res.measure("displacement", "global", "all")
    assert disp == pytest.approx(res.max) and disp < 0.05, str(res)
    wave = res.measure("velocity", "bead", "first_traverse")
    assert wave > 0.05 and wave > 3 * res.measure("displacement", "global", "first_traverse"), str(res)
    v = res.data["velocity_residual"].sel(norm="bead", window="first_traverse", lam=8.0)
    assert float(v.sel(bead=110)) > 10 * float(v.sel(bead=10))     # the break grows along the chain
    # the wave's speed changes: arrival times move by far more than in the unloaded case
    shift = res.data["relative_arrival_shift"].sel(lam=8.0)
    assert res.arrival_shift_max > 1e-5 > 100 * container_collapses["unloaded"].arrival_shift_max
    assert float(abs(shift.sel(bead=110))) > 1e-5
    s = res.summary()
    assert s["velocity_bead_first_traverse"] == wave and s["arrival_shift_max"] == res.arrival_shift_max


def test_collapse_metric_arguments_are_checked(container_collapses):
    res = container_collapses["unloaded"]
    with pytest.raises(cn.InputError, match=r"^quantity: 'force' was not compared"):
        res.measure("force")
    with pytest.raises(cn.InputError, match=r"^norm:"):
        res.measure("velocity", norm="peak")
    with pytest.raises(cn.InputError, match=r"^window:"):
        res.measure("velocity", window="late")
    with pytest.raises(cn.InputError, match=r"^quantity:"):
        cn.collapse_residual([(1.0, None)], quantity="energy")


def test_arrivals_are_located_on_the_solution_or_not_at_all():
    """Located arrivals do not depend on the output grid; without them nothing is solved and the windows are NaN."""
    chain = cn.Chain.uniform(12)
    shifts = []
    for n_out in (41, 161):
        scene = cn.Scene(chain, impact_velocity=0.2, t_end=1.5e-4, n_out=n_out)
        res = cn.collapse_residual(cn.lambda_sweep(scene, (1.0, 4.0), method="dp5", rtol=1e-10))
        shifts.append(res.arrival_time)
        assert res.arrival_shift_max < 1e-6 and math.isfinite(res.measure("velocity", window="first_traverse"))
    np.testing.assert_allclose(shifts[0], shifts[1], rtol=1e-12)     # independent of n_out
    sweep = cn.lambda_sweep(scene, (1.0, 4.0), method="dp5", rtol=1e-10)
    quiet = cn.collapse_residual(sweep, arrivals=False)
    assert quiet.max == pytest.approx(res.max, rel=1e-12)
    assert np.isnan(quiet.arrival_time).all() and math.isnan(quiet.arrival_shift_max)
    assert math.isnan(quiet.measure("velocity", window="first_traverse")) and math.isnan(quiet.split_time)
    with pytest.raises(cn.InputError, match=r"^arrivals: expected True"):
        cn.collapse_residual(sweep, arrivals="yes")


def test_force_residual_and_an_explicit_split():
    chain = cn.Chain.uniform(12)
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=1.5e-4, n_out=101,
                     quantities=("displacement", "velocity", "force"))
    sweep = cn.lambda_sweep(scene, (1.0, 4.0), method="dp5", rtol=1e-10)
    res = cn.collapse_residual(sweep, quantity="force", split_time=1e-3)   # beyond the window
    assert res.quantity == "force" and res.bead.tolist() == list(range(1, 12))
    assert res.max < 1e-6 and res.data["force_residual"].dims[-1] == "contact"
    assert math.isnan(res.measure("force", window="later"))             # an empty window is NaN, not 0
    assert res.measure("force", window="first_traverse") == res.measure("force", window="all")


def test_rescale_dataset_maps_the_sensor_force_and_the_dissipated_work_too():
    """Every recorded quantity collapses, not only x, v, force and energy (sensor was left unscaled)."""
    chain = cn.Chain.uniform(5, radius=2e-3, law=cn.Dashpot(c=0.5))
    scene = cn.Scene(chain, impact_velocity=0.1, t_end=4e-5, n_out=41,
                     quantities=("displacement", "velocity", "sensor"))
    runs = cn.lambda_sweep(scene, (1.0, 4.0), method="dp5", rtol=1e-11, scale_damping=True)
    rs = cn.rescale_dataset(cn.to_dataset(runs))
    for name in ("sensor", "dissipated", "displacement"):
        a, b = rs[name].isel(lam=0).values, rs[name].isel(lam=1).values
        assert np.nanmax(np.abs(b - a)) <= 1e-6 * np.nanmax(np.abs(a)), name
