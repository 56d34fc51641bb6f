"""The contact-law seam: one law object feeds the kernel, Jacobian, energy, statics and configs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

import chainode as cn
from chainode import contacts, kernel
from chainode._jit import njit
from chainode.contacts import CompiledLaw, ContactLaw, Parameter

V0 = 0.2

# the energy check of solve() flags the (intended) energy loss of the rate law below
pytestmark = pytest.mark.filterwarnings("ignore::chainode.SuspectResultWarning")


# A velocity-dependent law used only to exercise the seam (not a physical model shipped by chainode):
# F = k δ^p (1 + b δ̇), b in s m-1, no clipping. Its damping dF/dδ̇ = b k δ^p is not zero, so the
# Jacobian gains velocity columns and the kernel's dissipated power is b k δ^p δ̇².
class _RateCompiled(CompiledLaw):
    dissipative = True

    @staticmethod
    @njit
    def force(par, c, d, dd):
        return contacts.power_law_force(par[c, 0], par[c, 1], d) * (1.0 + par[c, 2] * dd)

    @staticmethod
    @njit
    def stiffness(par, c, d, dd):
        return contacts.power_law_stiffness(par[c, 0], par[c, 1], d) * (1.0 + par[c, 2] * dd)

    @staticmethod
    @njit
    def damping(par, c, d, dd):
        return contacts.power_law_force(par[c, 0], par[c, 1], d) * par[c, 2]

    @staticmethod
    @njit
    def potential(par, c, d):
        return contacts.power_law_potential(par[c, 0], par[c, 1], d)

    @staticmethod
    @njit
    def power(par, c, d, dd):
        return contacts.power_law_force(par[c, 0], par[c, 1], d) * par[c, 2] * dd * dd


@dataclass(frozen=True)
class _RateLaw(ContactLaw):
    name: ClassVar[str] = "test-rate"
    parameters: ClassVar[tuple[Parameter, ...]] = (contacts.K, contacts.P, Parameter("b", "s m-1", "rate factor"))
    b: float = 0.0

    def compiled(self, p):
        return _RateCompiled

    def extra_columns(self):
        return (self.b,)


def test_power_law_matches_its_closed_form_and_derivatives():
    law = cn.PowerLaw()
    for p in (1.5, 2.5):
        k, d = 3e9, 2e-6
        assert law.static_force(d, k, p) == pytest.approx(k * d**p, rel=1e-15)
        assert law.static_force(-d, k, p) == 0.0
        assert float(law.static_overlap(law.static_force(d, k, p), [k], [p])[0]) == pytest.approx(d, rel=1e-14)
    chain = cn.Chain.from_beads([2e-3] * 4, p=[1.5, 2.5, 1.5], k=[5e9, 1e14, 5e9])
    P = chain.kernel_params()
    assert len(P.kinds) == 1 and isinstance(P.kinds[0], contacts.PowerCompiled.Kind)
    x = np.array([3e-6, 1e-6, 0.0, 2e-6])
    f = kernel.forces(x, P)
    d = -np.diff(x)
    np.testing.assert_allclose(f, chain.k * np.maximum(d, 0.0) ** chain.p, rtol=1e-15)
    assert f[1] > 0 and f[2] == 0.0      # open contact: no force


def test_hertz_chains_use_the_hertz_variant_and_mixed_ones_dispatch():
    assert isinstance(cn.Chain.container().kernel_params().kinds[0], contacts.HertzCompiled.Kind)
    mixed = cn.Chain.uniform(5, right_wall=cn.Wall(1e14, 2.5))          # Hertz contacts, p = 2.5 wall
    P = mixed.kernel_params()
    assert [type(kd).law for kd in P.kinds] == [contacts.HertzCompiled, contacts.PowerCompiled]
    assert P.law[kernel.wall_row(P, 1)] == 1 and np.all(P.law[:-1] == 0)     # the wall's row: the last
    y = np.zeros(10)
    y[8] = 1e-6                                                           # last bead pressed into the wall
    out = np.empty(10)
    kernel.rhs(y, out, P)
    assert out[9] == pytest.approx(-1e14 * 1e-6**2.5 / mixed.mass[-1], rel=1e-14)


def test_laws_by_name_and_table_and_their_errors():
    assert cn.Chain.container(law="power").to_dict() == cn.Chain.container().to_dict()
    assert cn.Chain.container(law={"name": "power"}).law == cn.PowerLaw()
    with pytest.raises(cn.InputError, match=r"^law: unknown contact law 'hertzz'"):
        cn.Chain.uniform(3, law="hertzz")
    with pytest.raises(cn.InputError, match=r"^law: the 'power' law has no constant"):
        cn.Chain.uniform(3, law={"name": "power", "c": 1.0})
    with pytest.raises(cn.InputError, match=r"^law: expected one contact law or 2 of them"):
        cn.Chain.uniform(3, law=[cn.PowerLaw()] * 3)
    with pytest.raises(cn.InputError, match=r"^law: expected a contact law"):
        cn.Chain.uniform(3, law=1.5)


def test_per_contact_laws_round_trip_and_reach_the_kernel():
    laws = [cn.PowerLaw(), _RateLaw(b=0.5), cn.PowerLaw()]
    chain = cn.Chain.uniform(4, law=laws)
    assert chain.law_names == ["power", "test-rate"]
    assert cn.Chain.from_dict(chain.to_dict()).to_dict() == chain.to_dict()
    P = chain.kernel_params()
    assert P.dissipative and kernel.bands(P) == (3, 2)
    assert [int(c) for c in P.law[:-2]] == [0, 1, 0]              # then the two wall rows
    # the static solve (precompression) goes through the law too: equilibrium to roundoff
    loaded = cn.Chain.uniform(4, law=laws, right_wall="same", static_force=2.0)
    assert loaded.check_static_equilibrium() < 1e-12


def _rate_scene():
    chain = cn.Chain.uniform(6, law=_RateLaw(b=0.3), left_wall="same", right_wall="rigid", static_force=0.5)
    return cn.Scene(chain, impact_velocity=V0, t_end=2e-5, n_out=5)


def test_velocity_columns_of_the_jacobian_match_finite_differences():
    scene = _rate_scene()
    P = scene.kernel_params()
    rng = np.random.default_rng(3)
    n = 2 * scene.chain.n_beads
    y = np.zeros(n)
    y[0::2] = rng.normal(0, 2e-7, n // 2)
    y[1::2] = rng.normal(0, 0.1, n // 2)
    lb, ub = kernel.bands(P)
    ab = np.zeros((lb + ub + 1, n))
    kernel.jacobian_banded(y, ab, P)
    J = kernel.banded_to_dense(ab, lb, ub)
    Jfd = np.zeros((n, n))
    f0 = np.empty(n)
    f1 = np.empty(n)
    for j in range(n):
        h = 1e-12 if j % 2 == 0 else 1e-7
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        kernel.rhs(yp, f1, P)
        kernel.rhs(ym, f0, P)
        Jfd[:, j] = (f1 - f0) / (2 * h)
    scale = np.abs(Jfd).max(axis=1, keepdims=True) + 1e-300
    np.testing.assert_allclose(J / scale, Jfd / scale, atol=1e-6)
    assert np.any(J[1::2, 1::2] != 0.0)          # the velocity columns are there
    # with the elastic band (uband 1) the entries beyond it are left out, the rest is the same
    ab1 = np.zeros((lb + 2, n))
    kernel.jacobian_banded(y, ab1, P)
    J1 = kernel.banded_to_dense(ab1, lb, 1)
    mask = np.triu(np.ones((n, n)), 2) == 0
    np.testing.assert_array_equal(J1[mask], J[mask])


def test_dissipated_power_closes_the_energy_balance():
    scene = _rate_scene().with_(t_end=4e-5, n_out=41)
    P = scene.kernel_params()
    tr = cn.solve(scene, method="dp5", rtol=1e-10)
    Y = np.empty((tr.time.size, 2 * scene.chain.n_beads))
    Y[:, 0::2], Y[:, 1::2] = tr.displacement, tr.velocity
    E = kernel.energy_series(Y, P)
    W = np.array([kernel.dissipated_power(row, P) for row in Y])
    lost = np.concatenate([[0.0], np.cumsum(0.5 * (W[1:] + W[:-1]) * np.diff(tr.time))])
    assert E[-1] < 0.99 * E[0]                    # it does dissipate ...
    assert np.max(np.abs(E + lost - E[0])) < 2e-3 * E[0]      # ... what the power says (trapezoid rule)
    elastic = cn.Chain.uniform(6, left_wall="same", right_wall="rigid", static_force=0.5).kernel_params()
    assert kernel.dissipated_power(Y[-1], elastic) == 0.0


def test_every_solver_family_runs_a_per_contact_law():
    scene = _rate_scene()
    ref = cn.solve(scene, method="dp5", rtol=1e-11)
    scale = np.max(np.abs(ref.displacement))
    for method in ("RK45", "LSODA", "cvode-bdf", "cvode-adams"):
        tr = cn.solve(scene, method=method, rtol=1e-9)
        assert tr.stats.success, (method, tr.stats.message)
        assert np.max(np.abs(tr.displacement - ref.displacement)) < 1e-4 * scale, method


def test_configs_and_datasets_carry_the_law_name():
    from chainode.sweeps import scene_from_params

    s = scene_from_params({"chain": "uniform", "n_beads": 4, "law": "power", "n_out": 3, "t_end": 1e-5})
    assert s.chain.law == cn.PowerLaw()
    with pytest.raises(cn.InputError, match=r"^law: unknown contact law"):
        scene_from_params({"law": "no-such-law"})
    tr = cn.solve(s, method="dp5", rtol=1e-6)
    ds = cn.to_dataset(tr)
    assert ds.attrs["contact_law"] == "power"


def test_compiled_code_is_cached_under_the_stamp_of_every_compiled_source():
    from chainode import _jit

    assert {"contacts.py", "kernel.py", "solvers/_dopri.py"} <= set(_jit.COMPILED_SOURCES)
    loc = kernel.rhs._cache._impl._locator
    assert type(loc).__name__.startswith("Chainode") and loc.get_source_stamp() == _jit._STAMP
    # a function outside the package keeps numba's own locator
    assert not type(_RateCompiled.force._cache._impl._locator).__name__.startswith("Chainode")
