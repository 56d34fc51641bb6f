"""The closed forms of the two-body restitution: series, damped oscillator, clipping, calibration."""

import math

import numpy as np
import pytest

import chainode as cn


def test_dashpot_closed_forms_match_the_integrated_oscillator():
    for z in (0.02, 0.2, 0.5, 0.9):
        assert cn.dimensionless_restitution(2 * z, p=1.0, q=0.0, clipped=False) == pytest.approx(
            math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-9, abs=1e-12)
        assert cn.dashpot_restitution(z) == pytest.approx(math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-15)
    for z in (0.02, 0.2, 0.5, 0.9, 1.0, 1.5, 4.0):     # under-, critically and overdamped, clipped
        assert cn.dimensionless_restitution(2 * z, p=1.0, q=0.0) == pytest.approx(
            cn.dashpot_restitution(z, clipped=True), rel=1e-9)
    # continuity through critical damping, and clipping always raises e
    assert cn.dashpot_restitution(1 - 1e-9, clipped=True) == pytest.approx(math.exp(-2), rel=1e-7)
    assert cn.dashpot_restitution(1 + 1e-9, clipped=True) == pytest.approx(math.exp(-2), rel=1e-7)
    assert cn.dashpot_restitution(1.2) == 0.0 < cn.dashpot_restitution(1.2, clipped=True)
    for z in (0.01, 0.3, 0.8):
        assert cn.dashpot_restitution(z, clipped=True) > cn.dashpot_restitution(z)


def test_viscoelastic_series_coefficients_from_the_reduced_equation():
    """The integrated reduced equation reproduces C1 and C2; the truncation error is O(ε³)."""
    eps = np.array([0.0025, 0.005, 0.01, 0.02, 0.04])
    e = np.array([cn.dimensionless_restitution(x, clipped=False) for x in eps])
    coef = np.polynomial.polynomial.polyfit(eps, (e - 1.0) / eps, 3)      # (e − 1)/ε = −C1 + C2 ε + …
    assert -coef[0] == pytest.approx(cn.RESTITUTION_C1, abs=2e-5)
    assert coef[1] == pytest.approx(cn.RESTITUTION_C2, abs=2e-3)
    for x in (0.05, 0.1, 0.2):
        err = abs(cn.dimensionless_restitution(x, clipped=False) - cn.restitution_series(x))
        assert 0.3 * x**3 < err < 0.7 * x**3                              # third order, and not smaller
        assert abs(cn.dimensionless_restitution(x, clipped=False) - cn.restitution_series(x, order=1)) > 0.5 * x**2


def test_clipping_raises_restitution_at_order_five_halves():
    for x in (0.0025, 0.01):
        gain = cn.dimensionless_restitution(x) - cn.dimensionless_restitution(x, clipped=False)
        assert gain == pytest.approx(cn.clipping_gain(x), rel=0.02)
    assert cn.clipping_gain(0.01) == pytest.approx(4 / 15 * 0.01**2.5, rel=1e-12)
    assert cn.clipping_gain(0.02, p=1.0, q=0.0) == pytest.approx(2 * 0.01**2, rel=1e-12)    # 2ζ², g = 2ζ
    gain = cn.dashpot_restitution(0.01, clipped=True) - cn.dashpot_restitution(0.01)
    assert gain == pytest.approx(cn.clipping_gain(0.02, p=1.0, q=0.0), rel=0.05)


def test_epsilon_and_dimensionless_damping_agree():
    k, mu, v, A = 6.651e9, 2.091e-3 / 2, 0.2, 1e-7
    eps = cn.viscoelastic_epsilon(A, k, mu, v)
    assert cn.dimensionless_damping(1.5 * A * k, k, mu, v) == pytest.approx(eps, rel=1e-14)
    # ε ∝ v^(1/5); the dashpot's g = 2ζ does not depend on v for p = 1
    assert cn.viscoelastic_epsilon(A, k, mu, 32 * v) == pytest.approx(2 * eps, rel=1e-14)
    assert cn.dimensionless_damping(0.3, 2.0, 0.5, 7.0, p=1.0, q=0.0) == pytest.approx(
        2 * cn.damping_ratio(0.3, 2.0, 0.5), rel=1e-14)


@pytest.mark.parametrize("p, q", [(1.5, 0.5), (1.5, 0.0), (1.5, 1.5), (1.0, 0.0)])
def test_calibration_inverts_the_restitution(p, q):
    k, mu, v = 5.43e9, 2.3e-4, 0.3
    c = cn.damping_for_restitution(0.8, k, mu, v, p=p, q=q)
    g = cn.dimensionless_damping(c, k, mu, v, p=p, q=q)
    assert cn.dimensionless_restitution(g, p=p, q=q) == pytest.approx(0.8, abs=1e-10)
    assert cn.damping_for_restitution(1.0, k, mu, v, p=p, q=q) == 0.0


def test_bad_arguments_name_themselves():
    with pytest.raises(cn.InputError, match="damping_time"):
        cn.viscoelastic_epsilon(-1e-7, 1e9, 1e-3, 0.1)
    with pytest.raises(cn.InputError, match="epsilon"):
        cn.restitution_series(-0.1)
    with pytest.raises(cn.InputError, match="order"):
        cn.restitution_series(0.1, order=3)
    with pytest.raises(cn.InputError, match="zeta"):
        cn.dashpot_restitution(float("nan"))
    with pytest.raises(cn.InputError, match="clipped"):
        cn.dashpot_restitution(0.1, clipped="yes")
    with pytest.raises(cn.InputError, match="restitution"):
        cn.damping_for_restitution(1.2, 1.0, 1.0, 1.0)
    with pytest.raises(cn.InputError, match="^c:"):
        cn.dimensionless_damping(-1.0, 1.0, 1.0, 1.0)
    with pytest.raises(cn.InputError, match="^q:"):
        cn.clipping_gain(0.1, p=1.0, q=1.0)
