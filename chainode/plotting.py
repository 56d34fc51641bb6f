"""Figures from chainode datasets: bead time series and space-time pictures.

matplotlib is imported only when a function here is called, with the non-interactive
``Agg`` backend unless a backend was chosen already (figures go to files). Every
function takes a dataset made by :func:`chainode.to_dataset` or read by
:func:`chainode.load_dataset` (dims ``lam``, ``time``, ``bead``); times and
displacements are drawn in a :class:`~chainode.UnitSystem`, by default the paper's
program units (10 µm, 1.0102 ms).

Examples
--------
>>> import chainode as cn
>>> from chainode.plotting import plot_dataset
>>> scene = cn.Scene(cn.Chain.uniform(8), impact_velocity=0.1, t_end=8e-5, n_out=41)
>>> ds = cn.to_dataset([cn.solve(scene.with_(impact_velocity=0.1 * lam), method="DOP853", rtol=1e-8)
...                     for lam in (1, 2)])
>>> fig = plot_dataset(ds, bead=4)
>>> [ax.get_title() for ax in fig.axes[:2]]
['bead 4', 'lam = 1: velocity']
>>> import matplotlib.pyplot as plt; plt.close(fig)
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError
from .files import atomic_path, file_path
from .units import PROGRAM_UNITS, UnitSystem

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["default_bead", "plot_bead", "plot_spacetime", "plot_dataset", "plot_chain", "save_figure",
           "check_figure_path", "pyplot", "positive_part", "axis_label", "plot_collapse_along_chain"]

#: SI symbols of the quantities an axis may carry.
_SI_UNIT = {"length": "m", "mass": "kg", "time": "s", "velocity": "m s-1", "acceleration": "m s-2", "force": "N",
            "energy": "J", "momentum": "kg m s-1"}
_PREFIXES = ((1e-9, "n"), (1e-6, "µ"), (1e-3, "m"), (1.0, ""), (1e3, "k"))


def positive_part(values: Any) -> np.ndarray:
    """``values`` as floats with every entry that is not > 0 replaced by NaN: what a log axis can draw.

    Exact zeros (a residual before the wave arrives, the reference run compared with
    itself) are left out of a log plot, not drawn at an artificial floor such as 1e-18.

    Examples
    --------
    >>> from chainode.plotting import positive_part
    >>> positive_part([0.0, 1e-3, -2.0, 5.0]).tolist()
    [nan, 0.001, nan, 5.0]
    """
    a = np.array(values, dtype=float)
    a[~(a > 0)] = np.nan
    return a


def axis_label(name: str, kind: str | None, units: UnitSystem = PROGRAM_UNITS) -> str:
    """An axis label naming the unit system and, for program units, what one unit is in SI.

    Parameters
    ----------
    name : str
        What the axis shows, e.g. ``"t"`` or ``"x_28"``.
    kind : str or None
        ``"length"``, ``"time"``, ``"velocity"``, ``"force"`` … (``None``: a number without
        a unit, labelled ``(1)``).
    units : UnitSystem
        The unit system of the values drawn; default the program units.

    Examples
    --------
    >>> import chainode as cn
    >>> from chainode.plotting import axis_label
    >>> axis_label("t", "time")
    't (program units, 1 = 1.0102 ms)'
    >>> axis_label("x", "length", cn.SI), axis_label("residual", None)
    ('x (m)', 'residual (1)')
    """
    _check_units(units)
    if kind is None:
        return f"{name} (1)"
    if kind not in _SI_UNIT:
        raise InputError(f"kind: expected one of {sorted(_SI_UNIT)} or None, got {kind!r}")
    if units.name == "SI":
        return f"{name} ({_SI_UNIT[kind]})"
    one = float(units.to_si(1.0, kind))
    factor, prefix = next(((f, p) for f, p in reversed(_PREFIXES) if one >= f), _PREFIXES[0])
    unit = _SI_UNIT[kind]
    if kind == "mass":            # no "mkg": grams
        factor, prefix, unit = (1e-3, "", "g") if one >= 1e-3 else (1e-6, "m", "g")
    return f"{name} ({units.name}, 1 = {one / factor:.5g} {prefix}{unit})"


def save_figure(fig, path, *, dpi: int = 110, close: bool = True):
    """Write ``fig`` to ``path`` atomically, through :func:`chainode.files.atomic_path`.

    An interrupted write leaves the previous figure, if any, in place; the file is
    group-readable where the umask says so. The format follows the file name's suffix
    (PNG without one). Returns ``path``; closes the figure unless ``close=False``.
    """
    check_figure_path(path)
    target = file_path(path)
    fmt = target.suffix.lstrip(".") or "png"
    with atomic_path(target) as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt)
    if close:
        pyplot().close(fig)
    return path


def check_figure_path(path: Any, name: str = "path") -> None:
    """An InputError naming ``name`` unless ``path`` is a file name whose suffix matplotlib can write.

    A name without a suffix is written as PNG. Checked before a figure is drawn, so that a
    wrong suffix does not cost the drawing (and does not surface as matplotlib's ValueError).
    """
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise InputError(f"{name}: expected a file name (str or path-like), got {path!r}")
    target = os.fspath(path)
    if not target or os.path.isdir(target):
        raise InputError(f"{name}: {target!r} is a folder; give the image file to write")
    suffix = os.path.splitext(target)[1].lower().lstrip(".")
    if suffix:
        from matplotlib.backend_bases import FigureCanvasBase

        known = FigureCanvasBase.get_supported_filetypes()
        if suffix not in known:
            raise InputError(f"{name}: matplotlib cannot write a {suffix!r} image ({target!r}); use one of the "
                             f"suffixes {', '.join('.' + k for k in sorted(known))}")
    folder = os.path.dirname(os.path.abspath(target))
    if not os.path.isdir(folder):
        raise InputError(f"{name}: the folder {folder!r} does not exist")


def pyplot():
    """matplotlib.pyplot, with the Agg backend unless one was chosen already."""
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _require(ds: Any, name: str) -> None:
    if not hasattr(ds, "data_vars") or "lam" not in ds.dims or "bead" not in ds.dims:
        raise InputError("ds: expected a chainode dataset with dims (lam, time, bead)")
    if name not in ds:
        recorded = [q for q in ("displacement", "velocity") if q in ds]
        raise InputError(f"quantity: {name!r} was not recorded in this dataset; recorded: {recorded or 'none'}")


def _check_units(units: Any) -> None:
    if not isinstance(units, UnitSystem):
        raise InputError(f"units: expected a chainode UnitSystem (chainode.PROGRAM_UNITS or chainode.SI), "
                         f"got {units!r}")


def _check_lam(lam: Any) -> float:
    from ._validate import finite_scalar

    return finite_scalar("lam", lam, positive=True)


def _check_bead(ds: Any, bead: Any) -> int:
    """A recorded bead label: ``bead``, or :func:`default_bead` for None."""
    if bead is None:
        return default_bead(ds)
    if isinstance(bead, (bool, np.bool_)) or not isinstance(bead, (int, np.integer)):
        raise InputError(f"bead: expected a whole-number bead label (1-based), got {bead!r}")
    labels = [int(b) for b in ds["bead"].values]
    if bead not in labels:
        raise InputError(f"bead: bead {bead} was not recorded; recorded beads: {_ranges(labels)}")
    return int(bead)


def default_bead(ds: Any) -> int:
    """The bead to plot when none is asked for: 28 (the paper's) if recorded, else the middle one.

    Parameters
    ----------
    ds : xarray.Dataset
        A chainode dataset.

    Returns
    -------
    int
        A recorded 1-based bead label.
    """
    labels = [int(b) for b in ds["bead"].values]
    return 28 if 28 in labels else labels[len(labels) // 2]


def _lam_label(lam: float) -> str:
    return f"lam = {lam:g}"


def plot_bead(ds: Any, bead: int | None = None, *, quantity: str = "displacement", units: UnitSystem = PROGRAM_UNITS,
              ax: Axes | None = None) -> Axes:
    """One bead's displacement (or velocity) against time, one line per ``lam``.

    Each run is drawn against its own physical times (``time_phys``), so a λ-sweep shows
    the raw, uncollapsed motion.

    Parameters
    ----------
    ds : xarray.Dataset
        A chainode dataset.
    bead : int, optional
        1-based label of a recorded bead; default :func:`default_bead`.
    quantity : {'displacement', 'velocity'}
        What to draw.
    units : UnitSystem
        Units of both axes; default the program units.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import chainode as cn
    >>> from chainode.plotting import plot_bead
    >>> scene = cn.Scene(cn.Chain.uniform(4), impact_velocity=0.1, t_end=5e-5, n_out=21)
    >>> ax = plot_bead(cn.to_dataset(cn.solve(scene, method="DOP853", rtol=1e-8)), 2)
    >>> ax.get_xlabel(), ax.get_ylabel()
    ('time (program units)', 'displacement (program units)')
    >>> import matplotlib.pyplot as plt; plt.close(ax.figure)
    """
    _require(ds, quantity)
    _check_units(units)
    bead = _check_bead(ds, bead)
    if ax is None:
        _, ax = pyplot().subplots(figsize=(6.4, 4.0))
    kind = "length" if quantity == "displacement" else "velocity"
    for i in range(ds.sizes["lam"]):
        run = ds.isel(lam=i)
        t = units.from_si(run["time_phys"].values, "time")
        y = units.from_si(run[quantity].sel(bead=bead).values, kind)
        ax.plot(t, y, lw=1.2, label=_lam_label(float(run["lam"])))
    ax.set_xlabel(f"time ({units.label('time')})")
    ax.set_ylabel(f"{quantity} ({units.label(kind)})")
    ax.set_title(f"bead {bead}")
    if ds.sizes["lam"] > 1:
        ax.legend(fontsize="small", ncol=1 + ds.sizes["lam"] // 8)
    return ax


def plot_spacetime(ds: Any, lam: float | None = None, *, quantity: str | None = None,
                   units: UnitSystem = PROGRAM_UNITS, ax: Axes | None = None) -> Axes:
    """A space-time picture of one run: bead against time, the quantity as colour.

    Parameters
    ----------
    ds : xarray.Dataset
        A chainode dataset.
    lam : float, optional
        Which run (a value of the ``lam`` coordinate); default the first (smallest).
    quantity : {'velocity', 'displacement'}, optional
        The colour; default velocity if recorded, else displacement.
    units : UnitSystem
        Units of time and of the colour scale; default the program units.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import chainode as cn
    >>> from chainode.plotting import plot_spacetime
    >>> scene = cn.Scene(cn.Chain.uniform(4), impact_velocity=0.1, t_end=5e-5, n_out=21)
    >>> ax = plot_spacetime(cn.to_dataset(cn.solve(scene, method="DOP853", rtol=1e-8)))
    >>> ax.get_title(), ax.get_ylabel()
    ('lam = 1: velocity', 'bead')
    >>> import matplotlib.pyplot as plt; plt.close(ax.figure)
    """
    if quantity is None:
        quantity = "velocity" if hasattr(ds, "data_vars") and "velocity" in ds else "displacement"
    _require(ds, quantity)
    _check_units(units)
    lams = [float(v) for v in ds["lam"].values]
    lam = lams[0] if lam is None else _check_lam(lam)
    matches = [i for i, v in enumerate(lams) if np.isclose(v, lam, rtol=1e-9, atol=0.0)]
    if not matches:
        raise InputError(f"lam: no run at lam = {lam:g}; runs at {', '.join(f'{v:g}' for v in lams)}")
    run = ds.isel(lam=matches[0])
    if ax is None:
        _, ax = pyplot().subplots(figsize=(6.4, 4.0))
    kind = "length" if quantity == "displacement" else "velocity"
    t = units.from_si(run["time_phys"].values, "time")
    z = units.from_si(run[quantity].values, kind)          # (time, bead)
    vmax = float(np.nanmax(np.abs(z))) if np.isfinite(z).any() else 1.0
    vmax = vmax if vmax > 0 else 1.0
    cmap, vmin = ("RdBu_r", -vmax) if quantity == "velocity" else ("viridis", float(np.nanmin(z)))
    im = ax.pcolormesh(t, ds["bead"].values, z.T, cmap=cmap, vmin=vmin, vmax=vmax, shading="nearest",
                       rasterized=True)
    ax.figure.colorbar(im, ax=ax, label=f"{quantity} ({units.label(kind)})")
    ax.set_xlabel(f"time ({units.label('time')})")
    ax.set_ylabel("bead")
    ax.set_title(f"{_lam_label(float(run['lam']))}: {quantity}")
    return ax


def plot_dataset(ds: Any, bead: int | None = None, path: str | os.PathLike | None = None, *,
                 lam: float | None = None, units: UnitSystem = PROGRAM_UNITS, dpi: int = 150) -> Figure:
    """The figure ``chainode plot`` draws: a bead's displacement for every ``lam`` and a space-time picture.

    Parameters
    ----------
    ds : xarray.Dataset
        A chainode dataset with ``displacement`` recorded.
    bead : int, optional
        The bead of the left panel; default :func:`default_bead`.
    path : str or path-like, optional
        Save the figure there (PNG, or any format matplotlib knows by the suffix).
    lam : float, optional
        The run of the space-time picture; default the first.
    units : UnitSystem
        Units of the axes; default the program units.
    dpi : int
        Resolution of the saved file, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    See the module's example; ``chainode plot FILE.nc`` draws this figure from a file.
    """
    _require(ds, "displacement")
    _check_units(units)
    _check_bead(ds, bead)
    if lam is not None:
        _check_lam(lam)
    if path is not None:
        check_figure_path(path)
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.0, 4.2), layout="constrained")
    plot_bead(ds, bead, units=units, ax=a1)
    plot_spacetime(ds, lam, units=units, ax=a2)
    title = ds.attrs.get("title")
    if title:
        fig.suptitle(str(title), fontsize="medium")
    if path is not None:
        save_figure(fig, path, dpi=dpi, close=False)
    return fig


def plot_chain(chain: Any, path: str | os.PathLike | None = None, *, ax: Axes | None = None,
               title: str | None = None, label_every: int | None = None, dpi: int = 150) -> Figure:
    """Draw a chain to scale: each bead a circle of its radius, touching its neighbours.

    Beads are coloured by material (one colour per distinct material) and shaded by
    mass; walls are drawn as bars; bead labels (1-based) are written under some beads.
    The picture is drawn from the chain's own radii, materials and walls.

    Parameters
    ----------
    chain : Chain
        The chain (lengths in m; drawn in mm).
    path : str or path-like, optional
        Save the figure there.
    ax : matplotlib Axes, optional
        Draw into it instead of a new figure.
    title : str, optional
        Axes title; default a summary (beads, radii, mass range).
    label_every : int, optional
        Label every ``label_every``-th bead (default: about ten labels).
    dpi : int
        Resolution of the saved file.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import chainode as cn
    >>> fig = cn.plot_chain(cn.tapered_chain(12, taper=0.08))
    >>> from matplotlib.patches import Circle
    >>> sum(isinstance(p, Circle) for p in fig.axes[0].patches)
    12
    >>> import matplotlib.pyplot as plt; plt.close(fig)
    """
    from .chain import Chain

    if not isinstance(chain, Chain):
        raise InputError(f"chain: expected a chainode Chain, got {type(chain).__name__}")
    if path is not None:
        check_figure_path(path)
    M = chain.n_beads
    if label_every is None:
        label_every = max(1, M // 10)
    elif isinstance(label_every, bool) or not isinstance(label_every, (int, np.integer)) or label_every < 1:
        raise InputError(f"label_every: expected a whole number >= 1, got {label_every!r}")
    plt = pyplot()
    from matplotlib.patches import Circle, Rectangle

    r = chain.radius * 1e3
    centres = np.concatenate([[r[0]], r[0] + np.cumsum(r[:-1] + r[1:])])
    if ax is None:
        fig, ax = plt.subplots(figsize=(min(14.0, max(7.0, 0.12 * M + 3.0)), 2.2), layout="constrained")
    else:
        fig = ax.figure
    mats = chain.materials or (None,) * M
    names: list[Any] = []
    for m in mats:
        if m not in names:
            names.append(m)
    cmap = plt.get_cmap("tab10")
    mass = chain.mass
    lo, hi = float(mass.min()), float(mass.max())
    for i in range(M):
        shade = 0.45 + 0.55 * ((mass[i] - lo) / (hi - lo) if hi > lo else 1.0)
        colour = cmap(names.index(mats[i]) % 10)
        ax.add_patch(Circle((centres[i], 0.0), r[i], facecolor=colour, alpha=shade, edgecolor="k", linewidth=0.5))
        if i % label_every == 0 or i == M - 1:
            ax.text(centres[i], -r.max() * 1.25, str(i + 1), ha="center", va="top", fontsize=7)
    h = 1.2 * r.max()
    w = 0.15 * r.max()
    if chain.left_wall is not None:
        ax.add_artist(Rectangle((-w, -h), w, 2 * h, color="0.3"))
    if chain.right_wall is not None:
        ax.add_artist(Rectangle((centres[-1] + r[-1], -h), w, 2 * h, color="0.3"))
    ax.set_xlim(-2 * w, centres[-1] + r[-1] + 2 * w)
    ax.set_ylim(-1.8 * r.max(), 1.3 * r.max())
    ax.set_aspect("equal")
    ax.set_yticks([])
    ax.set_xlabel("position along the chain (mm)")
    if len(names) > 1:
        from matplotlib.patches import Patch

        ax.legend(handles=[Patch(color=cmap(j % 10), label=getattr(m, "name", None) or f"material {j + 1}")
                           for j, m in enumerate(names)], fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    if title is None:
        title = (f"{M} beads, radius {r.min():.3g}-{r.max():.3g} mm, mass ratio max/min {hi / lo:.3g}"
                 + (f", F0 = {chain.static_force:g} N" if chain.static_force else ""))
    ax.set_title(title, fontsize="small")
    if path is not None:
        save_figure(fig, path, dpi=dpi, close=False)
    return fig


def _ranges(labels: list[int]) -> str:
    from .dataset import label_ranges

    return label_ranges(np.asarray(labels))


def plot_collapse_along_chain(res: Any, ax: Axes | None = None, *, lam: float | None = None,
                              title: str | None = None) -> Axes:
    """The collapse measures of a :func:`chainode.collapse_residual` along the chain, on a log axis.

    For one ``λ`` against the reference, per bead: the displacement residual relative to the
    largest ``|x|`` of the run (the drift-dominated measure), the velocity residual relative
    to each bead's own peak over the first traverse (the wave), and the relative shift of the
    event-located arrival time (a change of the wave's speed). Entries that are exactly zero
    or not measured are left out, not drawn at a floor.

    Parameters
    ----------
    res : CollapseResidual or xarray.Dataset
        From :func:`chainode.collapse_residual`, or its ``data`` (as saved to a file and
        read back).
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure.
    lam : float, optional
        Which run against the reference; default the largest ``λ``.
    title : str, optional
        Default: what the panel shows and its largest values.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import chainode as cn
    >>> from chainode.plotting import plot_collapse_along_chain
    >>> scene = cn.Scene(cn.Chain.uniform(10, radius=2e-3), impact_velocity=0.1, t_end=1e-4, n_out=101)
    >>> res = cn.collapse_residual(cn.lambda_sweep(scene, (1, 8), method="dp5", rtol=1e-10))
    >>> ax = plot_collapse_along_chain(res)
    >>> [line.get_label() for line in ax.get_lines()][:2]
    ['displacement / max |x| (whole run)', 'velocity / own peak (first traverse)']
    >>> import matplotlib.pyplot as plt; plt.close(ax.figure)
    """
    from .similarity import CollapseResidual

    if isinstance(res, CollapseResidual):
        d, reference = res.data, float(res.reference)
    elif hasattr(res, "data_vars") and "relative_arrival_shift" in res and "reference_lam" in res.attrs:
        d, reference = res, float(res.attrs["reference_lam"])
    else:
        raise InputError(f"res: expected a CollapseResidual (from chainode.collapse_residual) or its data, got "
                         f"{type(res).__name__}")
    others = [float(lm) for lm in d["lam"].values if float(lm) != reference]
    if lam is None:
        lam = max(others)
    else:
        lam = _check_lam(lam)
        match = [lm for lm in others if np.isclose(lm, lam, rtol=1e-9, atol=0.0)]
        if not match:
            raise InputError(f"lam: no run at lam = {lam:g} against the reference; runs at "
                             f"{', '.join(f'{v:g}' for v in others)}")
        lam = match[0]
    if ax is None:
        _, ax = pyplot().subplots(figsize=(7.0, 4.0), layout="constrained")
    bead = np.asarray(d["bead"].values)
    lines = []
    if "displacement_residual" in d:
        lines.append(("displacement / max |x| (whole run)", "displacement",
                      d["displacement_residual"].sel(norm="global", window="all", lam=lam), "-", "tab:blue"))
    if "velocity_residual" in d:
        lines.append(("velocity / own peak (first traverse)", "velocity",
                      d["velocity_residual"].sel(norm="bead", window="first_traverse", lam=lam), "-", "tab:red"))
    lines.append(("|arrival shift| / arrival time", "arrival", abs(d["relative_arrival_shift"].sel(lam=lam)), "--",
                  "k"))
    drawn = []
    for label, short, da, ls, colour in lines:
        y = positive_part(da.values)
        if np.isfinite(y).any():
            ax.semilogy(bead, y, ls, color=colour, lw=1.2, label=label)
            drawn.append(f"{short} {np.nanmax(y):.2g}")
    ax.set_xlabel("bead")
    ax.set_ylabel(axis_label("residual", None))
    if title is None:
        title = f"λ = {lam:g} against λ = {reference:g}, largest: " + ", ".join(drawn)
    ax.set_title(title, fontsize="small")
    if drawn:
        ax.legend(fontsize="small", loc="best")
    return ax
