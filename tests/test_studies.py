"""Smoke tests: every study's quick mode runs, writes its netCDF and figures, and says the right physics."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import chainode as cn

STUDIES = Path(__file__).resolve().parent.parent / "studies"


def run_study(name, out):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(STUDIES / name), "--quick", "--out", str(out)], cwd=out.parent,
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def assert_png(path):
    assert path.exists() and path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_self_similarity_quick(tmp_path):
    out = tmp_path / "ss"
    text = run_study("self_similarity.py", out)
    assert "lam = 6" in text and "lam = 8" in text and "collapse residual" in text
    ds = cn.load_dataset(out / "self_similarity.nc")
    assert ds.lam.values.tolist() == [1.0, 6.0, 8.0] and ds.attrs["time_mapping"] == "scaled"
    # the file alone reproduces the collapse the script printed
    assert cn.collapse_residual(ds, arrivals=False).max == pytest.approx(ds.attrs["collapse_max"], rel=1e-12)
    assert ds.attrs["collapse_max"] < 1e-3
    assert abs(ds.attrs["fit_amplitude"] - 0.8) < 1e-6 and abs(ds.attrs["fit_time"] - 0.2) < 1e-6
    assert ds.attrs["arrival_shift_max"] < 1e-6                      # the wave's speed collapses too
    assert 0 < ds.attrs["verify_displacement"] < 1e-3 and "the 0.2 m/s run: estimated global error" in text
    raw = cn.load_dataset(out / "self_similarity_raw.nc")           # every run over the whole window
    t_end = raw.time_phys.max(dim="time")
    np.testing.assert_allclose(t_end, cn.PROGRAM_UNITS.to_si(2.0, "time"), rtol=1e-12)
    assert float(ds.time_phys.sel(lam=8.0).max()) < 0.7 * float(t_end.sel(lam=8.0))   # the scaled grid stops early
    with xr.open_dataset(out / "self_similarity_collapse.nc") as cd:      # what the figures draw
        assert float(abs(cd["relative_arrival_shift"]).max()) == pytest.approx(ds.attrs["arrival_shift_max"])
    for name in ("fig1_container.png", "fig2_bead28.png", "collapse_all_beads.png", "spacetime.png"):
        assert_png(out / name)


def test_precompression_quick(tmp_path):
    out = tmp_path / "pc"
    run_study("precompression.py", out)
    with xr.open_dataset(out / "loading.nc") as ld:
        ld = ld.load()
    assert ld.attrs["mm_residual"] > 1e-2                          # the mm reading breaks the collapse
    assert ld.attrs["mm_residual"] > ld.attrs["program_units_residual"]
    assert ld.attrs["mm_restored_residual"] < 1e-2 * ld.attrs["mm_residual"]
    r = ld.residual.isel(lam=-1).values
    assert np.all(np.diff(r) > 0) and np.all(ld.restored_residual.values < r)
    # the wave measures fire under loading and stay at the solver's level when delta0 is scaled with lam
    for name in ("program_units", "mm"):
        assert ld.attrs[f"{name}_velocity_first"] > 1e-2 and ld.attrs[f"{name}_arrival_shift"] > 1e-4
        assert ld.attrs[f"{name}_restored_velocity_first"] < 1e-3 and ld.attrs[f"{name}_restored_arrival_shift"] < 1e-8
    assert np.all(ld.velocity_first.values > 10 * ld.restored_velocity_first.values)
    assert np.all(np.diff(ld.arrival_shift.values) > 0)              # the wave's speed changes more with loading
    assert ld.fit_residual_max.values[0] < ld.attrs["fit_meaningful_below"] < ld.fit_residual_max.values[-1]
    for name in ("program_units", "mm"):
        for tag in ("fixed", "scaled", "raw"):
            cn.validate_dataset(out / f"fig3_{name}_{tag}.nc")
        with xr.open_dataset(out / f"fig3_{name}_collapse.nc") as cd:
            assert cd["velocity_residual"].dims == ("norm", "window", "lam", "bead")
    for name in ("fig3.png", "loading.png"):
        assert_png(out / name)


def test_exponents_quick(tmp_path):
    out = tmp_path / "ex"
    run_study("exponents.py", out)
    with xr.open_dataset(out / "exponents.nc") as ds:
        ds = ds.load()
    p = ds.p.values
    np.testing.assert_allclose(ds.amplitude, 2 / (p + 1), atol=1e-6)
    np.testing.assert_allclose(ds.time, (p - 1) / (p + 1), atol=1e-6)
    assert (out / "exponents.txt").read_text().count("\n") == p.size + 1
    assert_png(out / "exponents.png")


def test_reduced_models_quick(tmp_path):
    out = tmp_path / "rm"
    text = run_study("reduced_models.py", out)
    assert "within 1%" in text
    with xr.open_dataset(out / "validity_bca_backward.nc") as bca, xr.open_dataset(out / "validity_linear.nc") as lin:
        e_b, e_l = bca.displacement.values, lin.displacement.values
        assert np.all(np.diff(e_b) < 0) and e_b[0] > 0.2 and e_b[-1] < 0.01      # taper helps the BCA
        assert np.all(np.diff(e_l) < 0) and e_l[0] > 0.3 and e_l[-1] < 0.01      # loading helps the linear chain
        assert np.all(lin.speedup.values > 0) and lin.attrs["valid_to"] == lin.loading_ratio.values[-1]
    assert_png(out / "validity.png")


def test_chains_quick(tmp_path):
    out = tmp_path / "ch"
    run_study("chains.py", out)
    for name in ("tapered_forward", "tapered_backward", "dimer", "decorated", "impurity", "random"):
        assert_png(out / f"chain_{name}.png")


def test_container_energy_quick(tmp_path):
    out = tmp_path / "ce"
    text = run_study("container_energy.py", out)
    assert "self-similar to the solver's accuracy" in text
    with xr.open_dataset(out / "container_energy.nc") as ds:
        ds = ds.load()
    # unloaded, the fractions do not depend on v0; loading changes them
    assert ds.attrs["velocity_spread_transmitted"] < 1e-6 and ds.attrs["velocity_spread_trapped"] < 1e-6
    t = ds.transmitted_by_loading.values
    assert abs(t[-1] - t[0]) > 1e-2
    for name in ("transmitted", "trapped"):
        v = ds[f"{name}_by_ratio"].values
        assert np.all((v > 0) & (v < 1))
    # more small beads trap more of the energy
    assert ds.trapped_by_n_small.values[-1] > ds.trapped_by_n_small.values[0]
    assert_png(out / "container_energy.png")


def test_solitary_wave_quick(tmp_path):
    out = tmp_path / "sw"
    run_study("solitary_wave.py", out)
    with xr.open_dataset(out / "solitary_wave.nc") as ds:
        ds = ds.load()
    # measured, not assumed: the discrete wave is slower than the continuum one, by under 1.5 %
    assert np.all((ds.speed_difference < -0.002) & (ds.speed_difference > -0.015))
    assert abs(ds.attrs["speed_force_exponent"] - 1 / 6) < 1e-6
    assert np.all(np.abs(ds.peak_velocity / ds.v0 - 0.68) < 0.01)
    assert_png(out / "solitary_wave.png")


def test_dissipation_quick(tmp_path):
    out = tmp_path / "di"
    text = run_study("dissipation.py", out)
    assert "energy lost per section" in text and "fitted decay" in text
    with xr.open_dataset(out / "dissipation.nc") as ds:
        ds = ds.load()
    # restitution: the chain's solver against the reduced equation and the exact dashpot forms
    assert np.max(np.abs(ds.restitution - ds.restitution_reduced)) < 1e-7
    assert np.max(np.abs(ds.dashpot_restitution - ds.dashpot_exact_clipped)) < 1e-7
    assert np.min(np.abs(ds.dashpot_restitution - ds.dashpot_exact_unclipped)) > 1e-3   # clipping is seen
    excess = (ds.restitution - ds.restitution_series - ds.clipping_gain) / ds.epsilon**3
    assert np.all((excess > -1.0) & (excess < -0.3))              # beyond the series: clipping, then O(eps^3)
    # the leading pulse decays algebraically and stays a solitary wave (V ∝ v_m^(1/5))
    v = ds.peak_velocity.values
    assert v[-20] < 0.8 * v[10]
    assert ds.attrs["decay_algebraic_residual"] < 1e-3 < ds.attrs["decay_fit_residual"]
    assert abs(ds.attrs["speed_amplitude_exponent"] - 0.2) < 0.01
    # fixed damping breaks the collapse, the scaled constant restores it
    for name in ("viscoelastic", "background"):
        fixed, scaled = ds[f"collapse_{name}_fixed"].values, ds[f"collapse_{name}_scaled"].values
        assert fixed[0] < 1e-8 and np.all(fixed[1:] > 1e-4) and np.all(np.diff(fixed) > 0)
        assert np.all(scaled < 1e-8)
    # losses per section: their sum is the integrated work, and lost + held is the impact energy
    np.testing.assert_allclose(ds.lost_quadrature, ds.lost_integrated, rtol=1e-3)
    np.testing.assert_allclose(ds.lost_integrated + ds.section_stored.sum("section"), 1.0, atol=1e-6)
    assert np.all(ds.section_lost.sel(section="middle") > ds.section_lost.sel(section="left"))
    for name in ("restitution.png", "decay.png", "similarity.png", "sections.png"):
        assert_png(out / name)


def test_the_docs_take_figures_of_a_full_run_only(tmp_path):
    argv = [sys.executable, str(STUDIES / "dissipation.py"), "--quick", "--docs", "--out", str(tmp_path)]
    proc = subprocess.run(argv, env=dict(os.environ, MPLBACKEND="Agg"), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2 and "--docs: the documentation shows the full run" in proc.stderr
    assert not list(tmp_path.iterdir())                      # refused before anything ran


def test_every_figure_the_docs_show_is_written_by_a_study():
    """Each ``_static/*.png`` a page shows is ``<prefix><name>`` for a study whose ``--docs`` copies
    with that prefix and whose source names the figure (its name's first word)."""
    import re

    docs = STUDIES.parent / "docs"
    shown = set()
    for page in docs.glob("*.rst"):
        shown |= set(re.findall(r"_static/([\w.-]+\.png)", page.read_text()))
    studies = []
    for study in STUDIES.glob("*.py"):
        src = study.read_text()
        for mod in re.findall(r"from chainode import (\w+)|import chainode\.(\w+)", src):  # what draws for it
            path = STUDIES.parent / "chainode" / f"{mod[0] or mod[1]}.py"
            src += path.read_text() if path.exists() else ""
        for a, b in re.findall(r'add_docs_option\(ap, "([\w-]*)"\)|docs_prefix="([\w-]*)"', src):
            studies.append((a or b, src))

    def written(f):
        for prefix, src in studies:
            if not f.startswith(prefix):
                continue
            rest = f[len(prefix):]
            stem = re.escape(rest[:-len(".png")])
            if prefix and re.search(rf"[\"'][\w{{}}/ .-]*{stem}[\w{{}}.-]*[\"']", src):   # a string naming it
                return True
            names = re.findall(r"[\"']([\w{}-]+\.png)[\"']", src)          # the names the study writes
            if any(re.fullmatch(re.sub(r"\{\w*\}", r"[\\w-]+", n), rest) for n in names):
                return True
        return False

    assert len(shown) > 20 and len(studies) >= 9, "the patterns no longer find the docs' figures or the studies"
    assert not written("similarity_no_such_figure.png")
    orphans = sorted(f for f in shown if not written(f))
    assert not orphans, f"figures no study's --docs writes: {orphans}"
    for f in shown:                                     # and they exist
        assert (docs / "_static" / f).exists(), f


def test_docs_option_refused_with_quick_in_a_hand_written_command_line(tmp_path):
    argv = [sys.executable, str(STUDIES / "chains.py"), "--quick", "--docs", "--out", str(tmp_path / "c")]
    proc = subprocess.run(argv, env=dict(os.environ, MPLBACKEND="Agg"), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "--docs: the documentation shows the full run" in proc.stderr
    assert not (tmp_path / "c").exists()
