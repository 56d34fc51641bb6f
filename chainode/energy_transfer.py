"""Energy bookkeeping: energy per bead and per section, transfer across an interface.

The mechanical energy above the static state (:func:`chainode.kernel.energy`) is split
among the beads: each bead keeps its kinetic energy ``½ m v²`` and half of the elastic
energy of each of its two contacts; a wall contact's energy goes to its end bead. The
elastic energy of a contact is counted above its static state,

    e_c = U(δ_c) − U(δ0_c) − f0_c (δ_c − δ0_c)   (≥ 0),

so that precompressed (loaded) chains split into non-negative parts too; the linear
terms add up to the work of the static forces, and the bead energies sum to
:func:`chainode.kernel.energy` (to roundoff, at static equilibrium). A section is a
range of beads; sections that partition the chain add up to the whole energy.

Momentum is ``Σ m v`` over a section.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

from . import kernel
from ._jit import njit
from ._validate import finite_scalar
from .errors import InputError
from .scene import Scene
from .trajectory import Trajectory

__all__ = ["bead_energies", "default_sections", "section_energy", "interface_transfer", "trapped_energy"]


@njit
def _contact_energy(X, P, out_c, out_w):
    """Elastic energy above the static state of every contact (rows of ``X``)."""
    M = X.shape[1]
    for r in range(X.shape[0]):
        for c in range(M - 1):
            d0 = P.delta0[c]
            d = d0 + X[r, c] - X[r, c + 1]
            f0 = kernel.contact_force(P, c, d0, 0.0)
            out_c[r, c] = kernel.contact_potential(P, c, d) - kernel.contact_potential(P, c, d0) - f0 * (d - d0)
        for s in range(2):
            if P.wall[s] != 0:
                d0 = P.wall_delta0[s]
                d = d0 - X[r, 0] if s == 0 else d0 + X[r, M - 1]
                row = kernel.wall_row(P, s)
                f0 = kernel.contact_force(P, row, d0, 0.0)
                out_w[r, s] = kernel.contact_potential(P, row, d) - kernel.contact_potential(P, row, d0) - f0 * (d - d0)


def bead_energies(Y: np.ndarray, P: kernel.KernelParams) -> tuple[np.ndarray, np.ndarray]:
    """Kinetic and elastic energy (J) of every bead, for states ``Y``.

    Parameters
    ----------
    Y : ndarray, shape (n, 2M) or (2M,)
        Interleaved states ``[x, v, ...]``, SI.
    P : KernelParams

    Returns
    -------
    kinetic, elastic : ndarray, shape (n, M) or (M,)
        ``½ m v²`` and the bead's share of its contacts' elastic energy (see the module
        docs); ``kinetic + elastic`` summed over the beads is the chain's energy.

    Examples
    --------
    >>> import numpy as np
    >>> import chainode as cn
    >>> from chainode import kernel
    >>> from chainode.energy_transfer import bead_energies
    >>> P = cn.Chain.container(n_left=3, n_middle=4, n_right=3).kernel_params()
    >>> y = np.random.default_rng(1).normal(0, 1e-6, 20)
    >>> K, U = bead_energies(y, P)
    >>> bool(np.isclose(K.sum() + U.sum(), kernel.energy(y, P), rtol=1e-12))
    True
    """
    Y = np.asarray(Y, dtype=float)
    one = Y.ndim == 1
    Y2 = np.ascontiguousarray(Y.reshape(1, -1) if one else Y)
    X = np.ascontiguousarray(Y2[:, 0::2])
    V = Y2[:, 1::2]
    n, M = X.shape
    ec = np.zeros((n, max(M - 1, 0)))
    ew = np.zeros((n, 2))
    _contact_energy(X, P, ec, ew)
    kin = 0.5 * V * V / P.inv_mass
    el = np.zeros((n, M))
    el[:, :-1] += 0.5 * ec
    el[:, 1:] += 0.5 * ec
    el[:, 0] += ew[:, 0]
    el[:, -1] += ew[:, 1]
    return (kin[0], el[0]) if one else (kin, el)


def default_sections(scene_or_chain) -> dict[str, tuple[int, int]]:
    """Runs of beads of one radius and mass, as ``{name: (first, last)}`` (1-based labels).

    For the container: ``{'left': (1, 20), 'middle': (21, 120), 'right': (121, 140)}``;
    for other chains the runs are named ``'section 1'``, ``'section 2'``, ...; a striker
    (bead 0) is its own section ``'striker'``.

    Examples
    --------
    >>> import chainode as cn
    >>> from chainode.energy_transfer import default_sections
    >>> default_sections(cn.Chain.container())
    {'left': (1, 20), 'middle': (21, 120), 'right': (121, 140)}
    """
    from .chain import Chain

    if isinstance(scene_or_chain, Scene):
        chain, off = scene_or_chain.model_chain, scene_or_chain.label_offset
    elif isinstance(scene_or_chain, Chain):
        chain, off = scene_or_chain, 1
    else:
        raise InputError(f"scene_or_chain: expected a Scene or Chain, got {type(scene_or_chain).__name__}")
    r, m = np.asarray(chain.radius), np.asarray(chain.mass)
    start = 1 if off == 0 else 0
    runs, i = [], start
    while i < r.size:
        j = i
        while j + 1 < r.size and r[j + 1] == r[i] and m[j + 1] == m[i]:
            j += 1
        runs.append((i + off, j + off))
        i = j + 1
    names = ["left", "middle", "right"] if len(runs) == 3 else [f"section {k + 1}" for k in range(len(runs))]
    out = {"striker": (0, 0)} if off == 0 else {}
    out.update(dict(zip(names, runs)))
    return out


def _sections(scene: Scene, sections) -> dict[str, tuple[int, int]]:
    if sections is None:
        return default_sections(scene)
    lo, hi = scene.label_offset, scene.label_offset + scene.model_chain.n_beads - 1
    if isinstance(sections, Mapping):
        items = list(sections.items())
    elif isinstance(sections, Sequence) and not isinstance(sections, (str, bytes)):
        items = [(f"{a}-{b}" if np.ndim(r) == 1 and len(r) == 2 else str(r), r)
                 for r in sections for a, b in [tuple(r) if np.ndim(r) == 1 and len(r) == 2 else (None, None)]]
    else:
        raise InputError(f"sections: expected a dict {{name: (first, last)}} or a list of (first, last) bead "
                         f"ranges, got {sections!r}")
    out = {}
    for name, rng in items:
        if np.ndim(rng) != 1 or len(rng) != 2:
            raise InputError(f"sections: section {name!r} must be a (first, last) pair of bead labels, got {rng!r}")
        a, b = rng
        for x in (a, b):
            if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
                raise InputError(f"sections: section {name!r} has a label {x!r} that is not a whole number")
        if not lo <= a <= b <= hi:
            raise InputError(f"sections: section {name!r} = ({a}, {b}) must satisfy {lo} <= first <= last <= {hi}")
        out[str(name)] = (int(a), int(b))
    if not out:
        raise InputError("sections: give at least one section")
    return out


def _full_states(scene: Scene, X: np.ndarray, V: np.ndarray, labels: np.ndarray, what: str) -> np.ndarray:
    M = scene.model_chain.n_beads
    if labels.size != M:
        raise InputError(f"{what}: energies per section need every bead recorded; the run recorded "
                         f"{labels.size} of {M} (record with beads=None)")
    Y = np.empty((X.shape[0], 2 * M))
    Y[:, 0::2] = X
    Y[:, 1::2] = V
    return Y


def _section_dataset(scene: Scene, times: np.ndarray, Y: np.ndarray, sections) -> xr.Dataset:
    secs = _sections(scene, sections)
    P = scene.kernel_params()
    K, U = bead_energies(Y, P)
    V = Y[:, 1::2]
    m = 1.0 / P.inv_mass
    off = scene.label_offset
    names = list(secs)
    ks, us, ps = [], [], []
    for name in names:
        a, b = secs[name]
        sl = slice(a - off, b - off + 1)
        ks.append(K[:, sl].sum(axis=1))
        us.append(U[:, sl].sum(axis=1))
        ps.append((m[sl] * V[:, sl]).sum(axis=1))
    kin, el, mom = (np.stack(v, axis=1) for v in (ks, us, ps))
    total = np.array([kernel.energy(np.ascontiguousarray(y), P) for y in Y])
    e0 = total[0] if total[0] != 0 else 1.0
    first = np.array([secs[n][0] for n in names])
    last = np.array([secs[n][1] for n in names])
    return xr.Dataset(
        {"kinetic_energy": (("time", "section"), kin, {"long_name": "kinetic energy of the section", "units": "J"}),
         "elastic_energy": (("time", "section"), el, {"long_name": "elastic energy of the section (above the "
                                                                  "static state, shared contacts halved)",
                                                      "units": "J"}),
         "section_energy": (("time", "section"), kin + el, {"long_name": "energy of the section", "units": "J"}),
         "energy_fraction": (("time", "section"), (kin + el) / e0,
                             {"long_name": "energy of the section / the chain's energy at t_start", "units": "1"}),
         "momentum": (("time", "section"), mom, {"long_name": "momentum of the section", "units": "kg m s-1"}),
         "chain_energy": ("time", total, {"long_name": "energy of the whole chain", "units": "J"})},
        coords={"time": ("time", np.asarray(times, dtype=float), {"long_name": "time", "units": "s"}),
                "section": ("section", np.array(names, dtype=object), {"long_name": "section name"}),
                "first_bead": ("section", first, {"long_name": "first bead of the section"}),
                "last_bead": ("section", last, {"long_name": "last bead of the section"})},
    )


def section_energy(source: Trajectory | xr.Dataset, sections: Any = None, times: Any = None) -> xr.Dataset:
    """Kinetic and elastic energy and momentum per section, over time.

    Parameters
    ----------
    source : Trajectory or xarray.Dataset
        A run that recorded every bead's displacement and velocity, or a dataset of such
        runs (:func:`chainode.to_dataset`; the result gets a ``lam`` dimension).
    sections : dict or list, optional
        ``{name: (first, last)}`` bead labels (inclusive), or a list of ``(first, last)``;
        default :func:`default_sections` (for the container: left, middle, right).
    times : array_like, optional
        Times (s) at which to evaluate, by the method's own dense output
        (:func:`chainode.states_at`; a trajectory source only). Default: the recorded
        output times.

    Returns
    -------
    xarray.Dataset
        ``kinetic_energy``, ``elastic_energy``, ``section_energy`` (J),
        ``energy_fraction`` (of the chain's energy at ``t_start``) and ``momentum``
        (kg m s-1) on ``(time, section)``; ``chain_energy`` on ``time``.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.container(n_left=5, n_middle=10, n_right=5), impact_velocity=0.2,
    ...                  t_end=3e-4, n_out=31)
    >>> E = cn.section_energy(cn.solve(scene, method="dp5", rtol=1e-9))
    >>> E.section.values.tolist()
    ['left', 'middle', 'right']
    >>> bool(abs(E.energy_fraction.isel(time=-1).sum() - 1) < 1e-6)
    True
    """
    if isinstance(source, xr.Dataset):
        from .dataset import scene_from_dataset

        if times is not None:
            raise InputError("times: evaluating at other times needs a Trajectory source (a re-solve)")
        parts = []
        for j, lam in enumerate(np.atleast_1d(source["lam"].values)):
            scene = scene_from_dataset(source, float(lam))
            run = source.isel(lam=j)
            if "displacement" not in run or "velocity" not in run:
                raise InputError("source: the dataset must hold displacement and velocity")
            t = run["time_phys"].values if "time_phys" in run.coords else run["time"].values
            Y = _full_states(scene, run["displacement"].values, run["velocity"].values,
                             np.asarray(run["bead"].values), "source")
            ds = _section_dataset(scene, t, Y, sections)
            parts.append(ds.rename({"time": "time_index"}).assign_coords(time_index=np.arange(t.size)))
        out = xr.concat(parts, dim=xr.DataArray(np.atleast_1d(source["lam"].values), dims="lam", name="lam"),
                        coords="different", compat="equals")
        return out.rename({"time_index": "time"})
    if not isinstance(source, Trajectory):
        raise InputError(f"source: expected a Trajectory or a dataset, got {type(source).__name__}")
    scene = source.scene
    if times is not None:
        from .events import states_at

        t = np.atleast_1d(np.asarray(times, dtype=float))
        Y = states_at(source, t)
    else:
        if source.displacement is None or source.velocity is None:
            raise InputError("source: energies per section need recorded displacement and velocity")
        t = np.asarray(source.time)
        Y = _full_states(scene, source.displacement, source.velocity, np.asarray(source.bead), "source")
    return _section_dataset(scene, t, Y, sections)


def interface_transfer(source: Trajectory, contact: int, *, time: float | None = None) -> xr.Dataset:
    """Energy and momentum carried across an interface by the first passage of the wave.

    The interface is contact ``contact`` (between beads ``contact`` and ``contact + 1``).
    The first passage ends when the wave arrives (event-located,
    :func:`chainode.arrival_times`) at the last bead of the run of equal beads beyond
    the interface — the next interface or the chain's end — so that nothing reflected
    there can have come back; or at ``time``. At that moment the state comes from the
    method's own dense output (independent of the output grid) and

    - ``energy_transmitted`` = energy beyond the interface / the chain's energy,
    - ``energy_reflected`` = energy on the incident side / the chain's energy,
    - ``momentum_transmitted``, ``momentum_reflected``: the same for ``Σ m v``
      (the reflected part is negative when the incident side recoils),

    fractions of what the impact launched. For the first interface a wave meets these
    are the transmission and reflection coefficients of that interface; energy
    conservation makes the two energy fractions add up to 1 (to the solver's energy
    error), and for a free chain the two momentum fractions too.

    Parameters
    ----------
    source : Trajectory
    contact : int
        Contact label of the interface.
    time : float, optional
        End of the passage, in s; default the arrival beyond the interface (above).

    Returns
    -------
    xarray.Dataset
        Scalars ``energy_transmitted``, ``energy_reflected``, ``momentum_transmitted``,
        ``momentum_reflected``, ``passage_end`` (s), ``arrival_time`` (s, the wave
        reaching bead ``contact``); attribute ``end_bead`` (where the passage ends).

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.container(n_left=5, n_middle=10, n_right=5), impact_velocity=0.2,
    ...                  t_end=4e-4, n_out=5)
    >>> tr = cn.interface_transfer(cn.solve(scene, method="dp5", rtol=1e-10), 5)
    >>> bool(abs(tr.energy_transmitted + tr.energy_reflected - 1) < 1e-8)
    True
    >>> bool(abs(tr.momentum_transmitted + tr.momentum_reflected - 1) < 1e-8)
    True
    """
    from .events import SolveSpec, arrival_times, solve_spec, states_at

    if not isinstance(source, (Trajectory, SolveSpec)):
        raise InputError(f"source: expected a Trajectory or SolveSpec, got {type(source).__name__}")
    source = solve_spec(source)
    scene = source.scene
    lo, hi = scene.label_offset, scene.label_offset + scene.model_chain.n_beads - 2
    if isinstance(contact, (bool, np.bool_)) or not isinstance(contact, (int, np.integer)) or not lo <= contact <= hi:
        raise InputError(f"contact: expected a contact label {lo}..{hi} (contact c joins beads c and c+1), "
                         f"got {contact!r}")
    ch = scene.model_chain
    off = scene.label_offset
    r, mm = np.asarray(ch.radius), np.asarray(ch.mass)
    j = contact + 1 - off                       # 0-based first bead beyond the interface
    while j + 1 < r.size and r[j + 1] == r[contact + 1 - off] and mm[j + 1] == mm[contact + 1 - off]:
        j += 1
    end_bead = j + off
    arr = arrival_times(source, beads=sorted({int(contact), int(end_bead)}))
    t_arr = float(arr.sel(bead=int(contact)).item())
    if time is None:
        t_pass = float(arr.sel(bead=int(end_bead)).item())
        if not np.isfinite(t_pass):
            raise InputError(f"time: the wave does not reach bead {end_bead} (the end of the run beyond contact "
                             f"{contact}) within the window; lengthen t_end or give the end of the passage as "
                             "time (s)")
    else:
        t_pass = finite_scalar("time", time, unit="s")
        if not scene.t_start <= t_pass <= scene.t_end:
            raise InputError(f"time: {t_pass!r} s is outside the window [{scene.t_start!r}, {scene.t_end!r}] s")
    Y = states_at(source, [scene.t_start, t_pass])
    P = scene.kernel_params()
    K, U = bead_energies(Y, P)
    E = K + U
    m = 1.0 / P.inv_mass
    Pm = m * Y[:, 1::2]
    c0 = contact - scene.label_offset          # 0-based: beads 0..c0 are on the incident side
    e_in, p_in = E[0].sum(), Pm[0].sum()
    e_in = e_in if e_in != 0 else 1.0
    p_in = p_in if p_in != 0 else 1.0
    attrs = {"units": "1"}
    return xr.Dataset({
        "energy_transmitted": ((), E[1, c0 + 1:].sum() / e_in, {**attrs, "long_name": "energy beyond the interface "
                                                                 "/ energy launched"}),
        "energy_reflected": ((), E[1, :c0 + 1].sum() / e_in, {**attrs, "long_name": "energy on the incident side / "
                                                               "energy launched"}),
        "momentum_transmitted": ((), Pm[1, c0 + 1:].sum() / p_in, {**attrs, "long_name": "momentum beyond the "
                                                                    "interface / momentum launched"}),
        "momentum_reflected": ((), Pm[1, :c0 + 1].sum() / p_in, {**attrs, "long_name": "momentum on the incident "
                                                                  "side / momentum launched"}),
        "passage_end": ((), t_pass, {"long_name": "end of the first passage", "units": "s"}),
        "arrival_time": ((), t_arr, {"long_name": "arrival of the wave at the interface", "units": "s"}),
    }, attrs={"contact": int(contact), "end_bead": int(end_bead)})


def trapped_energy(source: Trajectory, section: tuple[int, int] | str, time: float | None = None) -> float:
    """Fraction of the chain's energy left in ``section`` at ``time`` (default ``t_end``).

    ``section`` is a ``(first, last)`` pair of bead labels or a name of
    :func:`default_sections`. The state at ``time`` comes from the method's own dense
    output (:func:`chainode.states_at`).
    """
    from .events import SolveSpec, solve_spec, states_at

    if not isinstance(source, (Trajectory, SolveSpec)):
        raise InputError(f"source: expected a Trajectory or SolveSpec, got {type(source).__name__}")
    source = solve_spec(source)
    scene = source.scene
    if isinstance(section, str):
        secs = default_sections(scene)
        if section not in secs:
            raise InputError(f"section: unknown section {section!r}; this chain has {list(secs)}")
        rng = secs[section]
    else:
        rng = _sections(scene, {"section": section})["section"]
    t = scene.t_end if time is None else finite_scalar("time", time, unit="s")
    if not scene.t_start <= t <= scene.t_end:
        raise InputError(f"time: {t!r} s is outside the window [{scene.t_start!r}, {scene.t_end!r}] s")
    Y = states_at(source, [scene.t_start, t])
    K, U = bead_energies(Y, scene.kernel_params())
    E = K + U
    a, b = rng[0] - scene.label_offset, rng[1] - scene.label_offset
    e0 = E[0].sum() if E[0].sum() != 0 else 1.0
    return float(E[1, a:b + 1].sum() / e0)
