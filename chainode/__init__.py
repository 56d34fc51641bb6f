"""chainode: numerical studies of one-dimensional granular chains.

Beads in a line touch through a power-law contact force ``F = k δ^p`` (Hertz:
p = 3/2); struck at one end, they carry solitary waves. chainode builds such chains
(:class:`Chain`), says what happens to them (:class:`Scene`), integrates them with a
choice of methods that share one physics kernel (:func:`solve`) and returns labelled
results (:class:`Trajectory`).

Examples
--------
>>> import chainode as cn
>>> chain = cn.Chain.container()              # the paper's granular container, SI units
>>> scene = cn.Scene(chain, impact_velocity=0.2, t_end=2.0204e-3, n_out=201)
>>> traj = cn.solve(scene, method="DOP853", rtol=1e-8)
>>> traj.displacement.shape
(201, 140)
"""

from __future__ import annotations

import importlib as _importlib
import importlib.util as _importlib_util
import sys as _sys
import types as _types
from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version
from typing import TYPE_CHECKING
from typing import Any as _Any

try:
    __version__ = _version("chainode")
except _PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

#: The public API: each name and the module that defines it. ``import chainode`` is quick
#: (no numba, scipy, xarray yet); a name is imported from its module when first used
#: (PEP 562), so a command such as ``chainode --help`` or a worker process pays only for what
#: it uses.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "benchmark": ("BenchmarkPoint", "Reference", "benchmark_point", "benchmark_scene", "make_reference",
                 "plot_work_precision", "save_benchmark", "time_to_error", "work_precision"),
    "chain": ("Chain", "Wall", "hertz_constant", "two_body_collision"),
    "chain_builders": ("decorated_chain", "dimer_chain", "impurity_chain", "random_chain", "tapered_chain"),
    "contact_validity": ("ContactValidityWarning", "OverlapValidity", "overlap_validity"),
    "contacts": ("ContactLaw", "PowerLaw"),
    "dataset": ("scene_from_dataset", "to_dataset"),
    "dissipation": ("Dashpot", "HuntCrossley", "ViscoelasticHertz"),
    "energy_transfer": ("interface_transfer", "section_energy", "trapped_energy"),
    "errors": ("ChainodeError", "DataError", "InputError", "SolverError", "WriteError"),
    "events": ("SolveSpec", "arrival_times", "locate_events", "solve_spec", "states_at"),
    "kernel": ("KernelParams",),
    "materials": ("STEEL", "Material"),
    "netcdf": ("load_dataset", "save_dataset", "validate_dataset"),
    "plotting": ("plot_bead", "plot_chain", "plot_dataset", "plot_spacetime"),
    "reduced": ("bca_validity", "linear_validity"),
    "restitution": ("RESTITUTION_C1", "RESTITUTION_C2", "clipping_gain", "damping_for_restitution",
                 "damping_ratio", "dashpot_restitution", "dimensionless_damping", "dimensionless_restitution",
                 "restitution_series", "viscoelastic_epsilon"),
    "run_config": ("RunConfig", "load_run_config", "run_from_config"),
    "scene": ("QUANTITIES", "Scene", "Striker"),
    "sensitivity": ("PerturbationGrowth", "perturbation_growth"),
    "similarity": ("CollapseResidual", "ExponentFit", "LambdaSweep", "ScaledRun", "ScalingExponents",
                 "chain_exponent", "collapse_residual", "fit_exponents", "lambda_sweep", "loading_ratio", "rescale",
                 "rescale_dataset", "scaled_scene", "scaling_exponents"),
    "solvers": ("MethodInfo", "available_methods", "solve"),
    "solvers.api": ("SuspectResultWarning",),
    "sweeps": ("SweepResult", "SweepSpec", "load_sweep_config", "open_sweep", "sweep", "unstack_grid"),
    "trajectory": ("SolverStats", "Trajectory"),
    "units": ("PROGRAM_UNITS", "SI", "UnitSystem"),
    "verify": ("ErrorEstimate", "verify"),
    "waves": ("NesterenkoWave", "nesterenko_wave", "pulse_train", "speed_force_law", "wave_diagnostics",
                 "wave_report"),
}
#: Former names, kept for old code: ``Sweep`` is :class:`LambdaSweep`.
_ALIASES = {"Sweep": ("similarity", "Sweep")}

_WHERE = {name: (module, name) for module, names in _EXPORTS.items() for name in names} | _ALIASES

__all__ = ["__version__", *(name for names in _EXPORTS.values() for name in names)]


def __getattr__(name: str) -> _Any:
    """A public name, imported from its module on first use; or a submodule (``chainode.kernel``)."""
    where = _WHERE.get(name)
    if where is not None:
        value = getattr(_importlib.import_module(f".{where[0]}", __name__), where[1])
        globals()[name] = value
        return value
    if not name.startswith("_") and _importlib_util.find_spec(f"{__name__}.{name}") is not None:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({n for n in globals() if not n.startswith("_")} | set(__all__) | {"__version__"})


class _Package(_types.ModuleType):
    """The package's module type: a public name shared with a submodule (``verify``) stays the public
    object when the submodule is imported (which would otherwise bind the module over it)."""

    def __setattr__(self, name: str, value: _Any) -> None:
        if name in _WHERE and isinstance(value, _types.ModuleType):
            return                           # the submodule stays in sys.modules, the name keeps its object
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package


if TYPE_CHECKING:  # the same names for type checkers and editors (tests/test_layout.py holds them to _EXPORTS)
    from .benchmark import (
        BenchmarkPoint,
        Reference,
        benchmark_point,
        benchmark_scene,
        make_reference,
        plot_work_precision,
        save_benchmark,
        time_to_error,
        work_precision,
    )
    from .chain import Chain, Wall, hertz_constant, two_body_collision
    from .chain_builders import decorated_chain, dimer_chain, impurity_chain, random_chain, tapered_chain
    from .contact_validity import ContactValidityWarning, OverlapValidity, overlap_validity
    from .contacts import ContactLaw, PowerLaw
    from .dataset import scene_from_dataset, to_dataset
    from .dissipation import Dashpot, HuntCrossley, ViscoelasticHertz
    from .energy_transfer import interface_transfer, section_energy, trapped_energy
    from .errors import ChainodeError, DataError, InputError, SolverError, WriteError
    from .events import SolveSpec, arrival_times, locate_events, solve_spec, states_at
    from .kernel import KernelParams
    from .materials import STEEL, Material
    from .netcdf import load_dataset, save_dataset, validate_dataset
    from .plotting import plot_bead, plot_chain, plot_dataset, plot_spacetime
    from .reduced import bca_validity, linear_validity
    from .restitution import (
        RESTITUTION_C1,
        RESTITUTION_C2,
        clipping_gain,
        damping_for_restitution,
        damping_ratio,
        dashpot_restitution,
        dimensionless_damping,
        dimensionless_restitution,
        restitution_series,
        viscoelastic_epsilon,
    )
    from .run_config import RunConfig, load_run_config, run_from_config
    from .scene import QUANTITIES, Scene, Striker
    from .sensitivity import PerturbationGrowth, perturbation_growth
    from .similarity import (
        CollapseResidual,
        ExponentFit,
        LambdaSweep,
        ScaledRun,
        ScalingExponents,
        Sweep,
        chain_exponent,
        collapse_residual,
        fit_exponents,
        lambda_sweep,
        loading_ratio,
        rescale,
        rescale_dataset,
        scaled_scene,
        scaling_exponents,
    )
    from .solvers import MethodInfo, available_methods, solve
    from .solvers.api import SuspectResultWarning
    from .sweeps import SweepResult, SweepSpec, load_sweep_config, open_sweep, sweep, unstack_grid
    from .trajectory import SolverStats, Trajectory
    from .units import PROGRAM_UNITS, SI, UnitSystem
    from .verify import ErrorEstimate, verify
    from .waves import NesterenkoWave, nesterenko_wave, pulse_train, speed_force_law, wave_diagnostics, wave_report
