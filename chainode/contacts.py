"""Contact laws: the one place where the force between two touching bodies is written.

A contact law says what force ``F`` (N, compressive > 0) a contact carries at overlap
``δ`` (m) and overlap rate ``δ̇`` (m s-1), with its derivatives, its stored energy and
the power it dissipates. Everything in chainode that needs a force takes it from here:
the right-hand side, the banded Jacobian, the energy, the static solve of a
precompressed chain, the Verlet frequency bound, CVODE's parameter block, datasets,
run configurations and sweeps.

Two layers:

:class:`ContactLaw`
    What a user gives (``Chain(..., law=PowerLaw())``): a frozen dataclass with the
    law's own constants, a :attr:`~ContactLaw.name` used in datasets and configs,
    its :attr:`~ContactLaw.parameters` with units, the static inversion (overlap at a
    given force and back) and the table of per-contact parameters handed to the
    compiled code. The per-contact constants ``k`` (N m-p) and ``p`` come from the
    chain (geometry and materials); a law adds its own after them.
:class:`CompiledLaw`
    The law's scalar formulas, compiled by numba: ``force``, ``stiffness`` (dF/dδ),
    ``damping`` (dF/dδ̇), ``potential`` (elastic energy) and ``power`` (dissipated),
    each called as ``f(par, c, d, dd)`` with ``par`` the ``(n_contacts, NPAR)`` table and
    ``c`` the contact's row. A :class:`ContactLaw` may pick among several compiled
    variants of the *same* formulas (:class:`PowerLaw` uses :class:`HertzCompiled` when
    every exponent is 1.5: ``d*sqrt(d)`` instead of ``d**p``); the variants call one
    function with a constant argument, so the equations are written once.

The kernel reaches the compiled functions through ``force``, ``stiffness``,
``damping``, ``potential`` and ``power`` of this module, which dispatch on the *type* of
the kernel's ``kinds`` tuple (one marker per compiled law present in the chain) and on
the per-contact law code: a chain of one law compiles to straight code, a chain mixing
laws to a branch per contact.

Adding a law
------------
One :class:`CompiledLaw` subclass (the formulas) and one :class:`ContactLaw` subclass
(constants, name, table), in this module or any module imported before the chain is
built; then tests against a closed form. A velocity-dependent law reads ``dd`` (elastic
laws ignore it), returns ``dF/dδ̇`` from ``damping``, the dissipated power
``(F − F_elastic) δ̇`` from ``power``, and its compiled class sets ``dissipative = True`` (the Jacobian then
needs :func:`chainode.kernel.bands` ``(3, 2)``: ``dv_c/dv_(c+1)`` sits on the second
super-diagonal). Clipping the total force at ``F ≥ 0`` belongs in ``force`` (and then
``damping`` and ``stiffness`` are zero where it clips). For example, a linear dashpot::

    class DashpotCompiled(CompiledLaw):
        dissipative = True

        @staticmethod
        @njit
        def force(par, c, d, dd):
            if d <= 0.0:
                return 0.0
            return max(power_law_force(par[c, 0], par[c, 1], d) + par[c, 2] * dd, 0.0)
        ...

    @dataclass(frozen=True)
    class Dashpot(ContactLaw):
        name: ClassVar[str] = "dashpot"
        c: float = 0.0            # N s m-1
        parameters: ClassVar[tuple[Parameter, ...]] = (K, P, Parameter("c", "N s m-1", "dashpot constant"))
        def compiled(self, p): return DashpotCompiled
        def extra_columns(self): return (self.c,)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, NamedTuple

import numba
import numpy as np
from numba.extending import overload

from ._jit import njit
from .errors import InputError

__all__ = ["NPAR", "Parameter", "CompiledLaw", "ContactLaw", "PowerLaw", "PowerCompiled", "HertzCompiled",
           "power_law_force", "power_law_stiffness", "power_law_potential", "LAWS", "LAW_MODULES", "known_laws",
           "law_from_spec",
           "force", "stiffness", "damping", "potential", "power", "K", "P"]

#: Columns of the compiled per-contact parameter table: ``k``, ``p``, then the law's own.
NPAR = 4

HERTZ_EXPONENT = 1.5


@dataclass(frozen=True)
class Parameter:
    """A parameter of a contact law: its name, SI unit and meaning."""

    name: str
    unit: str
    description: str


#: The per-contact constants every law of chainode has (columns 0 and 1 of the table).
K = Parameter("k", "N m-p", "contact constant")
P = Parameter("p", "1", "contact exponent (> 1)")


# ----------------------------------------------------------------- compiled formulas
@njit
def power_law_force(k, p, d):
    """``k max(d, 0)^p`` (N), with the Hertz form ``k d sqrt(d)`` for p = 1.5."""
    if d <= 0.0:
        return 0.0
    if p == 1.5:
        return k * d * math.sqrt(d)
    return k * d**p


@njit
def power_law_stiffness(k, p, d):
    """``dF/dδ = k p max(d, 0)^(p-1)`` (N m-1)."""
    if d <= 0.0:
        return 0.0
    if p == 1.5:
        return 1.5 * k * math.sqrt(d)
    return k * p * d ** (p - 1.0)


@njit
def power_law_potential(k, p, d):
    """``k max(d, 0)^(p+1) / (p+1)`` (J), with the Hertz form ``k d² sqrt(d) / 2.5`` for p = 1.5."""
    if d <= 0.0:
        return 0.0
    if p == 1.5:
        return k * d * d * math.sqrt(d) / 2.5
    return k * d ** (p + 1.0) / (p + 1.0)


def _kind_name(key: str) -> str:
    return "_kind_" + "".join(ch if ch.isalnum() else "_" for ch in key)


def _make_kind(key: str, law: type | None) -> type:
    """The marker class of the law ``key``, importable as ``chainode.contacts.<name>``.

    numba's disk cache pickles marker types by reference in its index; a marker of a law
    defined in a user's script, read back in a process that does not define it, resolves to a
    stand-in (see the module ``__getattr__``) that matches no compiled code.
    """
    name = _kind_name(key)
    kind = NamedTuple(name, [("code", int)])  # noqa: UP014 - one marker class per law, built at run time
    kind.__module__ = __name__
    kind.law = law
    globals()[name] = kind
    return kind


def __getattr__(name: str):
    if name.startswith("_kind_"):          # a marker of a law not defined in this process
        return _make_kind(name[len("_kind_"):], None)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class CompiledLaw:
    """The compiled formulas of a law (see the module docstring); subclass and give the five functions.

    ``force(par, c, d, dd)`` (N), ``stiffness`` = dF/dδ (N m-1), ``damping`` = dF/dδ̇ (N s m-1),
    ``potential(par, c, d)`` the elastic energy (J) and ``power`` the dissipated power (W), all
    numba-compiled static methods. Each subclass gets a marker type ``Kind`` (a named tuple
    holding its code) by which the kernel's dispatch finds it. ``dissipative = True`` (a law that
    depends on the overlap rate) widens the Jacobian's band (:func:`chainode.kernel.bands`).
    """

    dissipative: ClassVar[bool] = False
    #: The variant with every formula general (no constant folded in); ``None``: the class itself.
    general: ClassVar[type | None] = None

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        cls.Kind = _make_kind(f"{cls.__module__}.{cls.__qualname__}", cls)


@njit
def _no_rate(par, c, d, dd):
    """``0``: the damping and the dissipated power of an elastic law."""
    return 0.0


def _power_variant(name: str, doc: str, exponent: float | None = None,
                   general: type[CompiledLaw] | None = None) -> type[CompiledLaw]:
    """A compiled variant of the power law ``F = k max(δ, 0)^p`` (table columns k, p).

    ``exponent=None`` reads ``p`` from the table; a number makes it a compile-time constant
    (``1.5``: ``d*sqrt(d)`` with no ``pow``, the exponent's branches folded away). Every variant
    is this one body around :func:`power_law_force`, :func:`power_law_stiffness` and
    :func:`power_law_potential`: the formulas are written once.
    """
    if exponent is None:
        def exponent_of(par, c):
            return par[c, 1]
    else:
        fixed = float(exponent)

        def exponent_of(par, c):
            return fixed
    exponent_of = njit(exponent_of)

    def force(par, c, d, dd):
        return power_law_force(par[c, 0], exponent_of(par, c), d)

    def stiffness(par, c, d, dd):
        return power_law_stiffness(par[c, 0], exponent_of(par, c), d)

    def potential(par, c, d):
        return power_law_potential(par[c, 0], exponent_of(par, c), d)

    body = {"__doc__": doc, "__module__": __name__, "__qualname__": name, "exponent": exponent,
            "force": staticmethod(njit(force)), "stiffness": staticmethod(njit(stiffness)),
            "damping": staticmethod(_no_rate), "potential": staticmethod(njit(potential)),
            "power": staticmethod(_no_rate), "general": general}
    return type(name, (CompiledLaw,), body)


PowerCompiled = _power_variant("PowerCompiled", "``F = k max(δ, 0)^p`` with per-contact k and p (table columns 0, 1).")
HertzCompiled = _power_variant(
    "HertzCompiled", ":class:`PowerCompiled` with ``p = 1.5`` a compile-time constant (``d*sqrt(d)``, no ``pow``).",
    exponent=HERTZ_EXPONENT, general=PowerCompiled)


# ------------------------------------------------------------------------- dispatch
def _dispatcher(fname: str, nargs: int):
    """A function ``f(kinds, code, par, c, d[, dd])`` that calls ``fname`` of the law ``kinds[code]``.

    The law set is read from the *type* of ``kinds`` when the caller is compiled: one law
    gives a direct call, several a chain of branches on ``code``.
    """

    def stub(kinds, code, par, c, d, dd=0.0):
        raise NotImplementedError("contacts dispatch functions run only inside compiled code")

    stub.__name__ = stub.__qualname__ = fname

    @overload(stub, jit_options={"nogil": True})
    def _impl(kinds, code, par, c, d, dd=0.0):
        funcs = [getattr(t.instance_class.law, fname) for t in kinds.types]
        return _chain(funcs, 0, nargs)

    return stub


def _chain(funcs, i, nargs):
    f = funcs[i]
    if i == len(funcs) - 1:
        if nargs == 3:
            return lambda kinds, code, par, c, d, dd=0.0: f(par, c, d)
        return lambda kinds, code, par, c, d, dd=0.0: f(par, c, d, dd)
    rest_jit = numba.njit(_chain(funcs, i + 1, nargs))   # compiled into the caller; not cached alone
    if nargs == 3:
        def impl(kinds, code, par, c, d, dd=0.0):
            if code == i:
                return f(par, c, d)
            return rest_jit(kinds, code, par, c, d, dd)
    else:
        def impl(kinds, code, par, c, d, dd=0.0):
            if code == i:
                return f(par, c, d, dd)
            return rest_jit(kinds, code, par, c, d, dd)
    return impl


#: ``force(kinds, code, par, c, d, dd)``: the contact force (N) of row ``c`` (compiled code only).
force = _dispatcher("force", 4)
#: dF/dδ (N m-1).
stiffness = _dispatcher("stiffness", 4)
#: dF/dδ̇ (N s m-1).
damping = _dispatcher("damping", 4)
#: ``potential(kinds, code, par, c, d)``: elastic energy (J).
potential = _dispatcher("potential", 3)
#: Dissipated power (W).
power = _dispatcher("power", 4)


# ----------------------------------------------------------------------- user layer
#: Registered laws by name (filled by :class:`ContactLaw` subclasses; :func:`known_laws` loads them all).
LAWS: dict[str, type[ContactLaw]] = {}

#: The modules that define chainode's other laws (the dissipative ones), imported when a law is
#: looked up by name, so that a name is known whatever was imported before.
LAW_MODULES = ("chainode.dissipation",)


def known_laws() -> dict[str, type[ContactLaw]]:
    """Every registered law by name, chainode's own (:data:`LAW_MODULES`) loaded first."""
    import importlib

    for module in LAW_MODULES:
        importlib.import_module(module)
    return LAWS


@dataclass(frozen=True)
class ContactLaw:
    """Base class of contact laws (a frozen dataclass of the law's own constants).

    Subclasses set :attr:`name`, :attr:`parameters` (``K``, ``P`` and their own, with
    units), and implement :meth:`compiled` and :meth:`extra_columns`;
    the static inversion defaults to that of the elastic core ``k δ^p``.
    """

    name: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = (K, P)
    #: Largest strain ``δ / R*`` (overlap over the contact's reduced radius) at which the
    #: law is trusted as a model of the contact; :func:`chainode.solve` flags a run beyond
    #: it (:mod:`chainode.contact_validity`). 0.1: a Hertz contact radius ``sqrt(R* δ)`` of 0.32 R*.
    max_strain: ClassVar[float] = 0.1

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.name:
            LAWS[cls.name] = cls

    # -- compiled side
    def compiled(self, p: np.ndarray) -> type[CompiledLaw]:
        """The compiled variant for contacts with exponents ``p``."""
        raise NotImplementedError

    def extra_columns(self) -> tuple[float, ...]:
        """The law's own constants, table columns 2, 3, ... (SI)."""
        return ()

    def table(self, k: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The ``(n, NPAR)`` compiled parameter table of contacts with constants ``k`` (N m-p), ``p``."""
        k = np.asarray(k, dtype=float)
        out = np.zeros((k.shape[0], NPAR))
        out[:, 0] = k
        out[:, 1] = p
        for j, v in enumerate(self.extra_columns()):
            out[:, 2 + j] = v
        return out

    # -- static side (elastic core k δ^p; a law with another core overrides these)
    def static_overlap(self, force: float, k: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Overlap (m) at which contacts ``(k, p)`` carry the static force ``force`` (N): ``(F/k)^(1/p)``."""
        return (force / np.asarray(k, dtype=float)) ** (1.0 / np.asarray(p, dtype=float))

    def static_force(self, overlap: float, k: float, p: float) -> float:
        """Force (N) of a contact ``(k, p)`` at rest at ``overlap`` (m): the compiled force at ``δ̇ = 0``."""
        table = self.table(np.array([k]), np.array([p]))
        cl = self.compiled(np.array([p]))
        return float(_static_force(cl.Kind(0), table, float(overlap)))

    def overlap_bound(self, k: np.ndarray, p: np.ndarray, delta0: np.ndarray, energy: float) -> np.ndarray:
        """Largest overlaps (m) the contacts can reach with mechanical energy ``energy`` (J).

        The energy above the static state is a sum of non-negative terms, one per contact,
        ``U(δ) − U(δ0) − U'(δ0)(δ − δ0)``, plus the kinetic energy. For ``U = k δ^(p+1)/(p+1)``
        with ``p ≥ 1`` each contact term is at least ``U(δ − δ0)``, so no contact exceeds
        ``δ0 + ((p+1) E / k)^(1/(p+1))``. A contact that starts open (a gap, ``δ0 < 0``)
        carries no static force: its term is ``U(max(δ, 0))``, so its bound is
        ``((p+1) E / k)^(1/(p+1))`` itself. Dissipation only lowers the energy: the bound holds.
        """
        e = max(float(energy), 0.0)
        p = np.asarray(p, dtype=float)
        d0 = np.maximum(np.asarray(delta0, dtype=float), 0.0)
        return d0 + ((p + 1.0) * e / np.asarray(k, dtype=float)) ** (1.0 / (p + 1.0))

    # -- configs and datasets
    def to_dict(self) -> dict:
        """``{"name": ..., <constant>: value, ...}``; :func:`law_from_spec` reads it back."""
        return {"name": self.name, **asdict(self)}

    def describe(self) -> str:
        consts = ", ".join(f"{f.name}={getattr(self, f.name):g}" for f in fields(self))
        return f"{self.name}({consts})" if consts else self.name


@njit
def _static_force(kind, table, d):
    return force((kind,), 0, table, 0, d, 0.0)


@dataclass(frozen=True)
class PowerLaw(ContactLaw):
    """The elastic power law ``F = k max(δ, 0)^p`` (Hertz for p = 1.5).

    ``k`` (N m-p) and ``p`` are per contact, from the chain. Chains whose contacts of this
    law all have p = 1.5 run :class:`HertzCompiled`.

    Examples
    --------
    >>> from chainode.contacts import PowerLaw
    >>> law = PowerLaw()
    >>> law.static_force(1e-6, 1e10, 1.5)        # k δ^p: 1e10 * (1e-6)**1.5 N
    10.0
    >>> float(law.static_overlap(10.0, [1e10], [1.5])[0])
    1e-06
    """

    name: ClassVar[str] = "power"

    def compiled(self, p: np.ndarray) -> type[CompiledLaw]:
        p = np.asarray(p, dtype=float)
        return HertzCompiled if p.size and np.all(p == HERTZ_EXPONENT) else PowerCompiled


def law_from_spec(spec: Any, name: str = "law") -> ContactLaw:
    """A :class:`ContactLaw` from what a user or a config gives.

    ``None`` (the power law), a law object, a registered name (``"power"``) or a mapping
    ``{"name": ..., <constant>: value}``. Errors name the argument ``name``.
    """
    if spec is None:
        return PowerLaw()
    if isinstance(spec, ContactLaw):
        return spec
    laws = known_laws()
    if isinstance(spec, str):
        spec = {"name": spec}
    if isinstance(spec, dict):
        d = dict(spec)
        law_name = d.pop("name", None)
        if law_name not in laws:
            raise InputError(f"{name}: unknown contact law {law_name!r}; known laws: {sorted(laws)}")
        cls = laws[law_name]
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise InputError(f"{name}: the {law_name!r} law has no constant(s) {sorted(unknown)}; "
                             f"its constants: {sorted(known) or 'none'}")
        try:
            return cls(**d)
        except InputError:
            raise
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name}: {exc}") from None
    raise InputError(f"{name}: expected a contact law (e.g. chainode.PowerLaw()), its name {sorted(laws)} or "
                     f"a table {{name = ..., <constant> = ...}}; got {spec!r}")
