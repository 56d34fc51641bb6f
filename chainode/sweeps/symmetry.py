"""Symmetry-aware sweeps: solve once what the scaling law gives, rescale the rest.

A chain of one contact exponent ``p`` struck at ``λ v0`` moves as the chain struck at ``v0``,
stretched: ``X(t; λ v0) = λ^(2/(p+1)) X(t0 + λ^((p−1)/(p+1)) (t − t0); v0)``, provided that
everything else that carries a scale is scaled with ``λ`` too (:data:`SCALED_PARAMETERS`):
static forces by ``λ^(2p/(p+1))`` (static overlaps by ``λ^(2/(p+1))``), the constant of every
damping law by its own exponent (:meth:`chainode.ScalingExponents.damping`), gaps as lengths.
Points of a sweep whose parameters agree once so reduced are *images* of one another: they
form a :class:`Group`. One member, the *representative* (the fastest point), is
solved, at the union of every member's output times mapped onto its clock (so that no
point is interpolated, whatever window each records); every other member is the
representative's solution rescaled (:func:`member_record`), with its provenance in its
record: ``rescaled_from`` (the representative's index) and ``rescale_factor`` (``λ``).

A fraction ``verify`` of each group's rescaled members is also solved directly
(:func:`verification`): the relative disagreement is recorded as ``verify_residual``, and a
disagreement beyond the solver's own error flags the whole group. That error is the larger of
the solver's error bar (:func:`verify_bound`) and :data:`FLOOR_FACTOR` times the rounding
floor of the direct solve itself, measured at each check by solving the point once more with
its impact velocity one ulp higher (:func:`floor_params`): on a chaotic scene two direct
solves of the same point, one ulp apart, differ by more than the bar (:func:`verify_threshold`).

What is not an image of anything is solved directly: a point of a sweep with its own
builder, a parameter this module does not class (:data:`NEUTRAL_PARAMETERS`,
:data:`WINDOW_PARAMETERS`, :data:`SCALED_PARAMETERS`), a contact law it cannot scale, a
precompressed chain whose static force is not on the point's similarity line.

Examples
--------
>>> from chainode.sweeps.symmetry import SCALED_PARAMETERS
>>> e = SCALED_PARAMETERS["static_force"]
>>> e.quantity, e.exponent_text, round(e.exponent(1.5), 12)
('force', '2p/(p+1)', 1.2)
>>> names = ("law.damping_time", "law.c", "law.chi", "background_damping")
>>> [round(SCALED_PARAMETERS[k].exponent(1.5), 12) for k in names]
[-0.2, 0.2, -1.0, 0.2]
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..encoding import json_text
from ..errors import ChainodeError
from ..params import BUILDER_PARAMETERS
from .worker import TIME_ARRAYS

__all__ = [
    "ScaledParameter",
    "SCALED_PARAMETERS",
    "NEUTRAL_PARAMETERS",
    "LAW_PARAMETERS",
    "WINDOW_PARAMETERS",
    "DEFAULT_VERIFY",
    "VERIFY_FLOOR",
    "FLOOR_FACTOR",
    "merge_extra",
    "MAX_UNION_BYTES",
    "bytes_per_time",
    "recorded_bytes",
    "Group",
    "symmetry_key",
    "plan_groups",
    "member_record",
    "member_records",
    "GroupPart",
    "group_part",
    "verify_bound",
    "floor_params",
    "verify_threshold",
    "verification",
]

#: Fraction of each group's rescaled points a symmetric sweep also solves directly: at least one, the farthest
#: image first (a wrong grouping shows most there: its error grows with ``|log λ|``).
DEFAULT_VERIFY = 0.001

#: The least disagreement a check flags: below it two direct solves of the same point by two good
#: methods already differ (dp5 and DOP853 at rtol 1e-12 on the container over 2 program time units:
#: 3e-7 of ``max |x|``; the dynamics amplify every error after t ≈ 1.5).
VERIFY_FLOOR = 1e-6

#: How far above the direct solve's own rounding floor (:func:`floor_params`) a check's disagreement
#: may lie before it flags its group, when that floor exceeds the solver's error bar (:func:`verify_bound`).
#: Two direct solves one ulp of the impact velocity apart differ by the floor; a rescaled point, exact
#: but rounded differently, differs from the direct solve by as much (within a factor of a few).
FLOOR_FACTOR = 10.0

#: Most memory (bytes) the recording of one representative may take at the union of its members'
#: output times; a group whose union needs more is split.
MAX_UNION_BYTES = 64 * 2**20

#: Relative agreement of two static forces, overlaps or damping constants reduced to one velocity.
_MATCH_RTOL = 1e-12


@dataclass(frozen=True)
class ScaledParameter:
    """How a parameter of the parameter language follows the scaling group.

    Attributes
    ----------
    name : str
        The parameter (``law.<constant>`` for the constant of a contact law).
    quantity : str
        What it is: ``'velocity'``, ``'force'``, ``'length'``, ``'time'``, ``'damping'``.
    exponent_text : str
        The exponent ``σ`` of ``x → λ^σ x``, as text.
    exponent : callable
        ``σ(p)``.
    description : str
    """

    name: str
    quantity: str
    exponent_text: str
    exponent: Callable[[float], float] = field(repr=False)
    description: str = ""


def _law_exponent(cls) -> Callable[[float], float]:
    """The exponent of a rate law's constant, from the law itself (no second formula here)."""

    def sigma(p: float) -> float:
        return cls(**{cls.constant: 1.0}).scaling_exponent(p)

    return sigma


def _damping_exponent(q: float) -> Callable[[float], float]:
    def sigma(p: float) -> float:
        from ..similarity import scaling_exponents

        return scaling_exponents(p).damping(q)

    return sigma


def _scaled_parameters() -> dict[str, ScaledParameter]:
    from ..contacts import known_laws

    rows = [
        ScaledParameter("lam", "velocity", "1", lambda p: 1.0, "the impact-velocity factor: the group's coordinate"),
        ScaledParameter("v0", "velocity", "1", lambda p: 1.0, "the reference impact velocity"),
        ScaledParameter(
            "static_force",
            "force",
            "2p/(p+1)",
            lambda p: 2.0 * p / (p + 1.0),
            "precompression: static overlaps then scale as lengths",
        ),
        ScaledParameter("l0", "length", "2/(p+1)", lambda p: 2.0 / (p + 1.0), "static overlap of contact 1"),
        ScaledParameter("gap", "length", "2/(p+1)", lambda p: 2.0 / (p + 1.0), "initial gap of a loose contact"),
        ScaledParameter(
            "t_end",
            "time",
            "-(p-1)/(p+1)",
            lambda p: -(p - 1.0) / (p + 1.0),
            "the window: need not follow (the representative is solved at the union of its "
            "members' mapped output times)",
        ),
        ScaledParameter(
            "background_damping",
            "damping",
            "(p-1)/(p+1)",
            _damping_exponent(0.0),
            "a damping rate on each bead against a fixed frame (q = 0)",
        ),
    ]
    for name, cls in sorted(known_laws().items()):
        if getattr(cls, "dissipative", False) and getattr(cls, "constant", ""):
            sigma = _law_exponent(cls)
            rows.append(
                ScaledParameter(
                    f"law.{cls.constant}",
                    "damping",
                    f"(p-1-2q)/(p+1), q = {cls.__name__}.overlap_power(p) ({sigma(1.5):+.4g} at p = 1.5)",
                    sigma,
                    f"the damping constant of the {name!r} law",
                )
            )
    return {r.name: r for r in rows}


#: Which parameter scales with which exponent under ``v → λ v`` (see the module docstring).
SCALED_PARAMETERS: dict[str, ScaledParameter] = _scaled_parameters()

#: Parameters that are the same at every image (the chain, its contacts, what is recorded, the solver).
NEUTRAL_PARAMETERS = frozenset(
    (
        "chain n_left n_middle n_right r_large r_small radius_ratio n_beads radius material p k left_wall right_wall "
        "t_start beads quantities method rtol atol energy_bound strain_bound options"
    ).split()
) | frozenset(BUILDER_PARAMETERS)  # the chains of the literature: their geometry and materials

#: Parameters that hold contact laws: each law's damping constant scales with its own exponent
#: (``law.<constant>`` in :data:`SCALED_PARAMETERS`); a law with other constants is not scaled.
LAW_PARAMETERS = frozenset({"law", "contact_laws"})

#: Parameters of the time window: every member may record its own (see :data:`MAX_UNION_BYTES`).
WINDOW_PARAMETERS = frozenset({"t_end", "n_out", "scale_time"})


@dataclass(frozen=True)
class _Key:
    exact: tuple
    p: float
    velocity: float
    invariants: tuple[float, ...]


def symmetry_key(params: Mapping) -> _Key | str:
    """What a point's images share (exact part, ``p``, invariants), or why the point has none.

    The invariants are the scaled parameters reduced to unit impact velocity (``F0 / v^(2p/(p+1))``,
    a damping constant ``c / v^σ``); two points are images when their exact parts are equal and
    their invariants agree to 1e-12.
    """
    from ..params import resolve_params

    try:
        q = resolve_params(params)
    except ChainodeError as e:
        return f"its parameters do not resolve ({e})"
    return _key_of(q, {})


_ORDERS: list = [None, None]


def _orders() -> tuple[frozenset, tuple[str, ...], tuple[str, ...]]:
    """Every parameter the scaling group classes; the neutral ones and the scaled numbers (not the velocity,
    the window or a law's constant) in the order of a key. Computed once per state of the tables above."""
    tables = (NEUTRAL_PARAMETERS, WINDOW_PARAMETERS, LAW_PARAMETERS)
    names = tuple(SCALED_PARAMETERS)
    cached = _ORDERS[0]
    if cached is None or cached[1] != names or any(a is not b for a, b in zip(cached[0], tables)):
        _ORDERS[0] = (tables, names)
        _ORDERS[1] = (
            NEUTRAL_PARAMETERS | WINDOW_PARAMETERS | frozenset(SCALED_PARAMETERS) | LAW_PARAMETERS,
            tuple(sorted(NEUTRAL_PARAMETERS)),
            tuple(n for n in sorted(SCALED_PARAMETERS) if n not in ("lam", "v0", "t_end") and not n.startswith("law.")),
        )
    return _ORDERS[1]


def _key_of(q: Mapping, laws_seen: dict, texts: dict | None = None) -> _Key | str:
    """:func:`symmetry_key` of resolved parameters ``q``; ``laws_seen`` caches each law's build by its text
    (and each scaled parameter's exponent); ``texts``, if given, caches the text of the neutral values by
    their identities (the points of a sweep share the objects of its base: :func:`_resolved`)."""
    known, neutral_order, scaled_order = _orders()
    by_names = None if texts is None else texts.setdefault("names", {})
    by_values = None if texts is None else texts.setdefault("values", {})
    names = None if by_names is None else by_names.get(tuple(q))
    if names is None:           # the parameters not classed, and the neutral ones in the order of a key
        names = (sorted(k for k in q if k not in known), tuple(k for k in neutral_order if k in q))
        if by_names is not None:
            by_names[tuple(q)] = names
    unclassed, neutral = names
    if unclassed:
        return f"parameter(s) {unclassed} are not classed for the scaling group"
    v = q["lam"] * q["v0"]
    if not (isinstance(v, float) and math.isfinite(v) and v > 0):
        return "its impact velocity is not > 0"
    p = float(q["p"])
    invariants: list[float] = []
    laws = [("law", q["law"])] + sorted(
        (f"contact_laws.{t}", spec) for t, spec in (q.get("contact_laws") or {}).items()
    )
    law_part: tuple = ()
    for where, spec in laws:
        text = (where, repr(spec))
        if text not in laws_seen:
            laws_seen[text] = _law_of(where, spec)
        part = _law_invariant(laws_seen[text], v, p)
        if isinstance(part, str):
            return part
        law_part += (where, part[0])
        invariants.extend(part[1])
    if texts is None:
        exact = tuple((k, repr(q[k])) for k in neutral)
    else:           # the points of a sweep share most values (those of its base): their texts are made once
        values = tuple(q[k] for k in neutral)
        # each value by its identity (kept alive with the texts: an id is not reused meanwhile; the plan's
        # points share their lists and tables with the base and the defaults, _resolved), with the names
        ids = (neutral, *map(id, values))                                      # (small ints share an id)
        seen = by_values.get(ids)
        if seen is None:
            seen = by_values[ids] = (values, tuple(zip(neutral, map(repr, values))))
        exact = seen[1]
    exact += (("law", law_part),)
    for name in scaled_order:
        if name not in q:
            continue
        value = q[name]
        if value is None:
            exact += ((name, None),)
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{name} = {value!r} is not a number"
        sigma = laws_seen.get((_EXPONENT, name, p))
        if sigma is None:
            sigma = laws_seen[(_EXPONENT, name, p)] = SCALED_PARAMETERS[name].exponent(p)
        invariants.append(float(value) / v**sigma)
    return _Key(exact, p, float(v), tuple(invariants))


#: The tag of a scaled parameter's exponent among the entries of :func:`_key_of`'s cache.
_EXPONENT = "\x00exponent"


def _law_of(where: str, spec):
    """The contact law ``spec`` built, or why it does not build."""
    from ..contacts import law_from_spec

    try:
        return law_from_spec(spec, where)
    except ChainodeError as e:
        return f"its {where} does not build ({e})"


def _law_invariant(law, v: float, p: float) -> tuple[str, list[float]] | str:
    """A contact law's class and its damping constant reduced to unit velocity, or why it cannot be scaled."""
    if isinstance(law, str):
        return law
    if getattr(law, "dissipative", False):
        name = f"law.{getattr(law, 'constant', '')}"
        if name not in SCALED_PARAMETERS:
            return f"its contact law {getattr(law, 'name', law)!r} has no scaling exponent"
        return type(law).__name__, [float(getattr(law, law.constant)) / v ** SCALED_PARAMETERS[name].exponent(p)]
    if dataclasses.is_dataclass(law) and dataclasses.fields(law):
        return f"its contact law {getattr(law, 'name', law)!r} has constants the scaling group does not class"
    return type(law).__name__, []


def _same_invariants(a: Sequence[float], b: Sequence[float]) -> bool:
    return len(a) == len(b) and all(x == y or abs(x - y) <= _MATCH_RTOL * max(abs(x), abs(y)) for x, y in zip(a, b))


@dataclass(frozen=True, eq=False)
class Group:
    """Points that are images of one another, and how the representative is solved for them.

    Attributes
    ----------
    members : tuple of int
        Point indices, the representative (the fastest point) first, then by decreasing
        impact velocity.
    factors : tuple of float
        ``λ`` of each member relative to the representative (its impact velocity over the
        representative's; 1 for the representative).
    p : float
        Contact exponent of the chain.
    union : ndarray
        Output times at which the representative is solved, in s (its own clock).
    samples : tuple of ndarray
        For each member, the indices in ``union`` of its output times mapped onto that clock.
    times : tuple of ndarray
        Each member's own (physical) output times, in s.
    verify : tuple of int
        Rescaled members that are also solved directly.
    """

    members: tuple[int, ...]
    factors: tuple[float, ...]
    p: float
    union: np.ndarray
    samples: tuple[np.ndarray, ...]
    times: tuple[np.ndarray, ...]
    verify: tuple[int, ...]

    @property
    def rep(self) -> int:
        return self.members[0]


def _points_times(qs: Sequence[Mapping | None], layout) -> list[np.ndarray | None]:
    """Each point's physical output times as its scene would have them (``qs``: the points' resolved
    parameters), or None for a point whose ``q`` is None or whose times miss the layout (another start,
    number of times, or times that do not map onto the layout's within 1e-12). The points of one window
    and number of times are made by one ``np.linspace`` (the same numbers, row by row, as each scene's)."""
    from ..params import time_scale

    keys: list[tuple | None] = []
    for q in qs:
        key = None
        if q is not None:
            try:
                key = (float(q["t_start"]), float(q["t_end"]), time_scale(q), int(q["n_out"]))
            except ChainodeError:
                pass
        keys.append(key)
    windows: dict[tuple, list[float]] = {}
    for key in dict.fromkeys(k for k in keys if k is not None):
        t0, t_end, s, n = key
        if t0 + (t_end - t0) * s > t0 and n == layout.times.size and t0 == layout.t_start:
            windows.setdefault((t0, t_end, n), []).append(s)
    made: dict[tuple, np.ndarray] = {}
    span = float(np.max(np.abs(layout.times))) or 1.0
    for (t0, t_end, n), scales in windows.items():
        s = np.array(scales)
        t = np.linspace(t0, t0 + (t_end - t0) * s, n, axis=-1)        # row k: np.linspace(t0, t1[k], n)
        ref = t0 + (t - t0) / s[:, None]
        fits = np.all(np.abs(ref - layout.times) <= 1e-12 * span + 1e-12 * np.abs(layout.times), axis=1)
        made.update(((t0, t_end, sk, n), row) for sk, row, ok in zip(scales, t, fits) if ok)
    return [None if k is None else made.get(k) for k in keys]


def _resolved(spec) -> list[dict | str]:
    """Every point's resolved parameters (:func:`chainode.params.resolve_params`), or why they do not resolve.

    The base is checked once and each point's overrides on their own (parameters are checked one by one,
    :func:`chainode.params.check_params`), then checked together (:func:`chainode.params._complete_params`):
    the same values, and a point that fails is resolved again in full for the message of its own error.
    """
    from ..params import _complete_params, check_params, resolve_params

    def alone(i: int) -> dict | str:
        try:
            return resolve_params(spec.point_params(i))
        except ChainodeError as e:
            return f"its parameters do not resolve ({e})"

    try:
        base = check_params(spec.base)
    except ChainodeError:
        return [alone(i) for i in range(spec.n_points)]
    out: list[dict | str] = []
    for i in range(spec.n_points):
        try:
            out.append(_complete_params({**base, **check_params(spec.overrides(i))}, copy_defaults=False))
        except ChainodeError:
            out.append(alone(i))
    return out


def _union(mapped: Sequence[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """The sorted union of the mapped times (values closer than 1e-13 of the span merged), and each one's samples."""
    if len(mapped) > 1 and len({m.size for m in mapped}) == 1:
        aligned = _aligned_union(np.stack(mapped))
        if aligned is not None:
            return aligned
    return _sorted_union(mapped)


def _aligned_union(times: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]] | None:
    """:func:`_sorted_union` of the rows of ``times`` when each column's values merge into one time and no two
    columns' do (the members of a sweep with ``scale_time`` record the same times of the λ = 1 clock, to rounding):
    the same union (each column's least value) and samples (each member's own column), without a sort; None if
    the columns do not so merge."""
    lo, hi = times.min(axis=0), times.max(axis=0)
    span = max(float(times.max() - times.min()), float(np.max(np.abs(times))), 1e-300)
    gap = 1e-13 * span
    # within a column every difference of sorted neighbours is at most hi - lo (float subtraction is monotone);
    # between two columns the sorted neighbours are the first's largest and the next's least value
    if not (np.all(hi - lo <= gap) and np.all(lo[1:] - hi[:-1] > gap)):
        return None
    sample = np.arange(lo.size, dtype=np.int64)
    sample.flags.writeable = False        # one array for every member (read only)
    return lo, [sample] * times.shape[0]


def _sorted_union(mapped: Sequence[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """:func:`_union` of any mapped times: sorted, merged, and each time's nearest time of the union."""
    tau = np.concatenate(mapped)          # every member's times at once
    order = np.argsort(tau, kind="stable")
    allt = tau[order]
    span = max(float(allt[-1] - allt[0]), float(np.max(np.abs(allt))), 1e-300)
    keep = np.concatenate([[True], np.diff(allt) > 1e-13 * span])
    union = allt[keep]
    # the nearest time of the union to each, looked up in sorted order (the same indices, found faster)
    j = np.clip(np.searchsorted(union, allt), 1, max(union.size - 1, 1))
    left = np.maximum(j - 1, 0)
    right = np.minimum(j, union.size - 1)
    near = np.where(np.abs(union[left] - allt) <= np.abs(union[right] - allt), left, right).astype(np.int64)
    pick = np.empty_like(near)
    pick[order] = near
    return union, np.split(pick, np.cumsum([m.size for m in mapped])[:-1])


def _verify_choice(members: Sequence[int], factors: Sequence[float], fraction: float) -> tuple[int, ...]:
    rest = sorted(range(1, len(members)), key=lambda k: factors[k])
    if not rest or fraction <= 0:
        return ()
    n = min(len(rest), math.ceil(fraction * len(rest)))
    if n == 1:  # the farthest image: the most demanding check
        return (members[max(rest, key=lambda k: abs(math.log(factors[k])))],)
    picks = sorted({int(round(x)) for x in np.linspace(0, len(rest) - 1, n)})
    return tuple(members[rest[k]] for k in picks)


def bytes_per_time(layout) -> int:
    """Bytes the recording of one output time takes (every recorded array, and the time)."""
    q = set(layout.quantities)
    per_bead = sum(name in q for name in ("displacement", "velocity"))
    per_contact = sum(name in q for name in ("force", "overlap"))
    return 8 * (per_bead * layout.bead.size + per_contact * layout.contact.size + 2)


def recorded_bytes(layout, n_points: int) -> int:
    """Bytes the recorded arrays of ``n_points`` points of ``layout`` hold (:func:`bytes_per_time` at each of
    their output times): what a sweep of one task compares with
    :data:`~chainode.sweeps.writer.PARALLEL_MIN_BYTES` to choose where its blocks are written."""
    return int(n_points) * layout.times.size * bytes_per_time(layout)


def _close(members: list[int], keys: list[_Key], times: list[np.ndarray], layout, fraction: float) -> list[Group]:
    """The groups of one set of images (split where one union would exceed :data:`MAX_UNION_BYTES`)."""
    t0 = float(layout.t_start)
    most = max(2, MAX_UNION_BYTES // bytes_per_time(layout))
    out: list[Group] = []
    start = 0
    while start < len(members):
        stop = len(members)
        while True:
            v_rep = keys[start].velocity
            f = [keys[k].velocity / v_rep for k in range(start, stop)]
            b = (keys[start].p - 1.0) / (keys[start].p + 1.0)
            mapped = [t0 + fk**b * (times[k] - t0) for fk, k in zip(f, range(start, stop))]
            union, samples = _union(mapped)
            if union.size <= most or stop - start == 1:
                break
            stop = start + max(1, (stop - start) // 2)
        mem = tuple(members[start:stop])
        out.append(
            Group(
                members=mem,
                factors=tuple(f),
                p=keys[start].p,
                union=union,
                samples=tuple(samples),
                times=tuple(times[start:stop]),
                verify=_verify_choice(mem, f, fraction),
            )
        )
        start = stop
    return out


def plan_groups(spec, layout, *, fraction: float) -> tuple[list[Group], dict[int, str]]:
    """The groups of images of a sweep, and why each other point is solved directly.

    Deterministic in the configuration alone (a resumed sweep plans the same groups).
    Groups of one point are not returned: that point is solved directly.
    """
    if spec.builder is not None:
        return [], {i: "the sweep has its own builder" for i in range(spec.n_points)}
    buckets: dict[tuple, list[tuple[list[int], list[_Key], list[np.ndarray]]]] = {}
    alone: dict[int, str] = {}
    laws_seen: dict = {}
    texts: dict = {}
    keyed: dict[int, _Key] = {}
    resolved = _resolved(spec)
    for i, q in enumerate(resolved):
        key = q if isinstance(q, str) else _key_of(q, laws_seen, texts)
        if isinstance(key, str):
            alone[i] = key
            resolved[i] = None
        else:
            keyed[i] = key
    times = _points_times(resolved, layout)
    del resolved, texts
    for i, key in keyed.items():
        t = times[i]
        if t is None:
            alone[i] = "its output times do not fit the sweep's"
            continue
        for mem, ks, ts in buckets.setdefault((key.exact, key.p), []):
            if _same_invariants(ks[0].invariants, key.invariants):
                mem.append(i), ks.append(key), ts.append(t)
                break
        else:
            buckets[(key.exact, key.p)].append(([i], [key], [t]))
    groups: list[Group] = []
    for sets in buckets.values():
        for mem, ks, ts in sets:
            # the fastest point first: it is the representative, and with one physical window for every
            # point the others' windows map inside its own (no solve past the window any point asks for)
            order = sorted(range(len(mem)), key=lambda k: (-ks[k].velocity, mem[k]))
            mem, ks, ts = [mem[k] for k in order], [ks[k] for k in order], [ts[k] for k in order]
            for g in _close(mem, ks, ts, layout, fraction):
                if len(g.members) == 1:
                    alone[g.rep] = "no other point of the sweep is its image"
                else:
                    groups.append(g)
    groups.sort(key=lambda g: g.rep)
    return groups, alone


def member_record(group: Group, k: int, solution: Mapping) -> dict:
    """The record of ``group.members[k]``: the representative's ``solution`` rescaled by its factor.

    Displacements and overlaps are multiplied by ``λ^(2/(p+1))``, velocities by ``λ``, forces
    by ``λ^(2p/(p+1))``, energies and the dissipated work by ``λ²``, at the member's samples of
    the union (:func:`member_records` of one member).
    """
    return member_records(group, solution, [k])[group.members[k]]


def member_records(group: Group, solution: Mapping, ks: Sequence[int] | None = None) -> dict[int, dict]:
    """The records of the members ``group.members[k]`` for ``k`` in ``ks`` (default all), by point index.

    The same numbers as :func:`member_record` member by member, each quantity rescaled for all
    of them in one array operation: each value is a solved output of the representative
    (selected, not interpolated) times the member's power of ``λ``.
    """
    ks = list(range(len(group.members))) if ks is None else list(ks)
    return _rescaled_records(group.rep, group.p, len(group.members), int(group.union.size),
                             [group.members[k] for k in ks], [group.factors[k] for k in ks],
                             [group.samples[k] for k in ks], [group.times[k] for k in ks], solution)


@dataclass(frozen=True, eq=False)
class GroupPart:
    """Some members of a group with what their records are made of: a small task for another process.

    :func:`group_part` makes it, :meth:`records` makes the members' records: the same as
    :func:`member_records` of the whole group (the representative's solution is kept only at the
    output times these members sample, each value the same number).

    Attributes
    ----------
    rep : int
        The group's representative (the point the members are rescaled from).
    p : float
        Contact exponent of the chain.
    group_size, union_size : int
        Members of the whole group, and output times of its union (the members' provenance).
    members : tuple of int
        The point indices of these members.
    factors : tuple of float
        Each member's ``λ`` relative to the representative.
    samples : tuple of ndarray
        Each member's indices in the kept output times of ``solution``.
    times : tuple of ndarray
        Each member's own (physical) output times, in s.
    solution : dict
        The representative's record at the kept output times.
    """

    rep: int
    p: float
    group_size: int
    union_size: int
    members: tuple[int, ...]
    factors: tuple[float, ...]
    samples: tuple[np.ndarray, ...]
    times: tuple[np.ndarray, ...]
    solution: dict

    def records(self) -> dict[int, dict]:
        """The members' records by point index (:func:`member_records`)."""
        return _rescaled_records(self.rep, self.p, self.group_size, self.union_size, list(self.members),
                                 list(self.factors), list(self.samples), list(self.times), self.solution)


#: The arrays of a record along the output times.


def group_part(group: Group, solution: Mapping, ks: Sequence[int]) -> GroupPart:
    """The members ``group.members[k]`` for ``k`` in ``ks`` as a :class:`GroupPart`.

    The representative's ``solution`` is kept at the output times of the union these members
    sample, and nowhere else: about one block's worth of arrays for a long union, the union
    itself (a few kB) when the members sample the same times.
    """
    ks = list(ks)
    if not ks:
        raise ValueError("group_part: ks names no member of the group")
    samples = [np.asarray(group.samples[k]) for k in ks]
    sampled = np.zeros(group.union.size, dtype=bool)
    flat = np.concatenate(samples)
    sampled[flat] = True
    kept = np.flatnonzero(sampled)
    sol = dict(solution)
    if kept.size < group.union.size:
        for name in TIME_ARRAYS:
            if sol.get(name) is not None:
                sol[name] = np.asarray(sol[name])[kept]
        position = (np.cumsum(sampled) - 1)[flat].astype(np.int64)    # each sample's index among the kept
        samples = np.split(position, np.cumsum([x.size for x in samples])[:-1])
    return GroupPart(rep=group.rep, p=group.p, group_size=len(group.members), union_size=int(group.union.size),
                     members=tuple(group.members[k] for k in ks), factors=tuple(group.factors[k] for k in ks),
                     samples=tuple(samples), times=tuple(group.times[k] for k in ks), solution=sol)


def _rescaled_records(rep: int, p: float, group_size: int, union_size: int, members: Sequence[int],
                      factors: Sequence[float], samples: Sequence[np.ndarray], times: Sequence[np.ndarray],
                      solution: Mapping) -> dict[int, dict]:
    """The records of ``members`` (the representative ``rep`` among them or not) rescaled from ``solution``."""
    if not members:
        return {}
    lam = np.array(factors, dtype=float)
    amp, force = lam ** (2.0 / (p + 1.0)), lam ** (2.0 * p / (p + 1.0))
    same = len({s.size for s in samples}) == 1
    idx = np.stack(samples) if same else None

    def scaled(name, factor):
        a = solution[name]
        if a is None:
            return [None] * len(members)
        a = np.asarray(a)
        if same:
            sel = a[idx]  # (members, times, ...): one gather
            return list(sel * factor.reshape((-1,) + (1,) * (sel.ndim - 1)))
        return [a[s] * f for s, f in zip(samples, factor)]

    columns = {
        "displacement": scaled("displacement", amp),
        "velocity": scaled("velocity", lam),
        "force": scaled("force", force),
        "overlap": scaled("overlap", amp),
        "energy": scaled("energy", lam**2),
        "dissipated": scaled("dissipated", lam**2),
    }
    s = dict(solution["stats"])
    base_extra = _parse_extra(s.get("solver_extra", "{}"))
    b = (p - 1.0) / (p + 1.0)
    out = {}

    def provenance(is_rep: bool, f: float) -> dict:
        return {
            "symmetry": "representative" if is_rep else "rescaled",
            "rescaled_from": rep,
            "rescale_factor": f,
            "group_size": group_size,
            "union_times": union_size,
        }

    # The rescaled members' solver_extra differ only in their factor: one JSON text with a placeholder
    # for it, filled in per member (the text json.dumps writes for each, a float as repr writes it).
    template = _extra_text(base_extra, {**provenance(False, 1.0), "rescale_factor": _FACTOR_SLOT,
                                        "source_nrhs": s["nrhs"]})
    slot = json.dumps(_FACTOR_SLOT)
    templated = template.count(slot) == 1
    for j, (m, f) in enumerate(zip(members, factors)):
        if m == rep:
            stats = {**s, "solver_extra": _extra_text(base_extra, provenance(True, f)), "rescaled_from": -1,
                     "rescale_factor": 1.0}
        else:
            extra_text = (template.replace(slot, float.__repr__(float(f))) if templated and math.isfinite(f)
                          else _extra_text(base_extra, {**provenance(False, f), "source_nrhs": s["nrhs"]}))
            t0 = float(times[j][0])
            stats = {
                **s,
                "nrhs": 0,
                "njac": 0,
                "nsteps": 0,
                "nreject": 0,
                "wall_time": 0.0,
                "t_reached": t0 + (float(s["t_reached"]) - t0) / f**b,
                "message": f"rescaled from point {rep} by lam = {f:.12g} (exact: X(t; lam v) = "
                f"lam^(2/(p+1)) X(lam^((p-1)/(p+1)) t; v)); its solver said: {s['message']}",
                "solver_extra": extra_text,
                "rescaled_from": rep,
                "rescale_factor": f,
            }
        stats["verify_residual"] = float("nan")
        out[m] = {
            **{name: col[j] for name, col in columns.items()},
            "time_phys": np.asarray(times[j], dtype=float),
            "radius": solution["radius"],
            "mass": solution["mass"],
            "impact_velocity": float(solution["impact_velocity"]) * f,
            "stats": stats,
        }
    return out


#: A placeholder for a member's factor in the solver_extra text of a group's rescaled members.
_FACTOR_SLOT = "\x00chainode rescale factor\x00"


def _parse_extra(text: str) -> dict:
    """The solver's ``solver_extra`` JSON as a dict (non-JSON or a non-dict kept under ``'solver'``)."""
    import json

    try:
        d = json.loads(text) if text else {}
    except ValueError:
        d = {}
    return d if isinstance(d, dict) else {"solver": d}


def _extra_text(base: dict, more: dict) -> str:
    """``base`` updated with ``more`` (plain Python values; a NaN float is written as null) as JSON text
    (:func:`chainode.encoding.json_text`)."""
    more = {k: (None if isinstance(v, float) and v != v else v) for k, v in more.items()}
    return json_text({**base, **more})


def merge_extra(text: str, **more) -> str:
    """The ``solver_extra`` JSON ``text`` of a point with ``more`` added (NaN written as null)."""
    return _extra_text(_parse_extra(text), {k: float(v) for k, v in more.items()})


def verify_bound(params: Mapping, bound: float | None = None) -> float:
    """The disagreement beyond which a rescaled point is flagged: ``bound``, else the solver's own error bar.

    The solver's bar is that of :mod:`chainode.benchmark`: ``WRONG_FACTOR · rtol`` (the global
    error of an adaptive method on the container is honestly up to ~6e4 × rtol), at least
    :data:`VERIFY_FLOOR` and at most ``ERROR_BOUND`` (1 %).
    """
    if bound is not None:
        return float(bound)
    from ..benchmark import ERROR_BOUND, WRONG_FACTOR
    from ..params import solver_settings

    rtol = solver_settings(params).get("rtol")
    if not isinstance(rtol, (int, float)) or isinstance(rtol, bool) or not rtol > 0:
        return ERROR_BOUND
    return min(max(WRONG_FACTOR * float(rtol), VERIFY_FLOOR), ERROR_BOUND)


def floor_params(params: Mapping, ulps: int = 1) -> dict:
    """A point's parameters with its reference impact velocity ``v0`` ``ulps`` ulps higher (lower if negative).

    The direct solve of these differs from the point's own by the rounding floor of the
    direct solve itself: on a chaotic scene (the container after t ≈ 1.5) a one-ulp change
    of the input moves the output by far more than one ulp (1e-7 of ``max |x|`` at rtol
    1e-12 over 2 program time units, 5e-6 to 2e-5 at rtol 1e-10), and no comparison of a rescaled
    point with a direct solve can agree better than that.
    """
    from ..params import resolve_params

    if isinstance(ulps, bool) or not isinstance(ulps, (int, np.integer)) or ulps == 0:
        raise ValueError(f"ulps: expected a nonzero whole number, got {ulps!r}")
    v0 = float(resolve_params(params)["v0"])
    for _ in range(abs(int(ulps))):
        v0 = float(np.nextafter(v0, np.inf if ulps > 0 else -np.inf))
    return {**params, "v0": v0}


def verify_threshold(bound: float, floor: float, given: bool = False) -> float:
    """The disagreement beyond which a check flags its group.

    ``bound`` (:func:`verify_bound`) raised to :data:`FLOOR_FACTOR` times the direct solve's
    own rounding floor ``floor`` (NaN: not measured) unless the bound was ``given``.
    """
    if given or not floor == floor:
        return float(bound)
    return max(float(bound), FLOOR_FACTOR * float(floor))


def verification(rescaled: Mapping, direct: Mapping) -> float:
    """The relative disagreement of a rescaled record and a direct solve of the same point.

    ``max |x_r − x_d| / max |x_d|`` over the displacements (the velocities if only they are
    recorded; NaN if neither is, or the direct solve failed). Displacements are what the
    self-similarity law and the solver's tolerance speak of; the velocities of the light beads
    late in a window carry more of the solver's own error.
    """
    if not direct["stats"]["success"]:
        return float("nan")
    for name in ("displacement", "velocity"):
        a, b = rescaled.get(name), direct.get(name)
        if a is None or b is None:
            continue
        scale = float(np.max(np.abs(b)))
        return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / (scale or 1.0)
    return float("nan")
