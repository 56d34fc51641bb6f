"""Figure helpers of the trust work: log axes without floors, labelled units, collapse measures along the chain."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import chainode as cn  # noqa: E402
from chainode.plotting import axis_label, plot_collapse_along_chain, positive_part  # noqa: E402


def test_positive_part_leaves_zeros_out_instead_of_flooring_them():
    y = positive_part(np.array([0.0, 3e-300, -1.0, np.nan, 2.0]))
    assert np.isnan(y[[0, 2, 3]]).all()
    assert y[1] == 3e-300 and y[4] == 2.0  # tiny positive values are drawn as they are


def test_axis_labels_name_the_unit_system_and_its_scale():
    assert axis_label("t", "time") == "t (program units, 1 = 1.0102 ms)"
    assert axis_label("x", "length") == "x (program units, 1 = 10 µm)"
    assert axis_label("v", "velocity", cn.SI) == "v (m s-1)"
    with pytest.raises(cn.InputError, match=r"^kind: expected one of"):
        axis_label("t", "duration")
    with pytest.raises(cn.InputError, match=r"^units:"):
        axis_label("t", "time", units="program")


@pytest.fixture(scope="module")
def chain_collapses():
    chain = cn.Chain.uniform(12, right_wall="same")
    out = {}
    for name, c in (
        ("unloaded", chain),
        ("loaded", chain.with_static_force(chain.static_force_for_overlap(3e-8, contact=1))),
    ):
        scene = cn.Scene(c, impact_velocity=0.2, t_end=1.2e-4, n_out=121)
        out[name] = cn.collapse_residual(cn.lambda_sweep(scene, (1.0, 8.0), method="dp5", rtol=1e-10))
    return out


def test_collapse_along_the_chain_draws_what_the_residual_measured(chain_collapses):
    for res in chain_collapses.values():
        ax = plot_collapse_along_chain(res)
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        arrival = lines["|arrival shift| / arrival time"].get_ydata()
        np.testing.assert_array_equal(arrival, positive_part(abs(res.data["relative_arrival_shift"].sel(lam=8.0))))
        v = lines["velocity / own peak (first traverse)"].get_ydata()
        assert np.nanmax(v) == pytest.approx(res.measure("velocity", "bead", "first_traverse"))
        assert "λ = 8 against λ = 1" in ax.get_title()
        again = plot_collapse_along_chain(res.data)  # from the labelled data, as a file gives it back
        assert [ln.get_label() for ln in again.get_lines()] == list(lines) and again.get_title() == ax.get_title()
        plt.close("all")
    # the panel shows a break where there is one and none where the law holds
    assert chain_collapses["unloaded"].arrival_shift_max < 1e-7
    assert chain_collapses["loaded"].arrival_shift_max > 1e-3
    assert chain_collapses["loaded"].measure("velocity", "bead", "first_traverse") > 1e-2
    assert chain_collapses["unloaded"].measure("velocity", "bead", "first_traverse") < 1e-6


def test_collapse_along_the_chain_checks_its_arguments(chain_collapses):
    with pytest.raises(cn.InputError, match=r"^res: expected a CollapseResidual"):
        plot_collapse_along_chain({"max": 1.0})
    with pytest.raises(cn.InputError, match=r"^lam: no run at lam = 3"):
        plot_collapse_along_chain(chain_collapses["unloaded"], lam=3.0)
    plt.close("all")
