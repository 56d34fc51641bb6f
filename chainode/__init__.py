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

from importlib.metadata import PackageNotFoundError, version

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
from .similarity import Sweep as Sweep  # the former name of LambdaSweep, kept for old code
from .solvers import MethodInfo, available_methods, solve
from .solvers.api import SuspectResultWarning
from .sweeps import SweepResult, SweepSpec, load_sweep_config, open_sweep, sweep, unstack_grid
from .trajectory import SolverStats, Trajectory
from .units import PROGRAM_UNITS, SI, UnitSystem
from .verify import ErrorEstimate, verify
from .waves import NesterenkoWave, nesterenko_wave, pulse_train, speed_force_law, wave_diagnostics, wave_report

try:
    __version__ = version("chainode")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = [
    "__version__",
    "Chain", "Wall", "hertz_constant", "two_body_collision", "ContactLaw", "PowerLaw",
    "tapered_chain", "dimer_chain", "decorated_chain", "impurity_chain", "random_chain", "plot_chain",
    "Reference", "BenchmarkPoint", "make_reference", "benchmark_point", "work_precision", "time_to_error",
    "save_benchmark", "plot_work_precision", "benchmark_scene",
    "to_dataset", "scene_from_dataset", "save_dataset", "load_dataset", "validate_dataset",
    "ChainodeError", "DataError", "InputError", "SolverError", "WriteError",
    "SolveSpec", "solve_spec", "states_at", "locate_events", "arrival_times",
    "NesterenkoWave", "nesterenko_wave", "wave_diagnostics", "pulse_train", "speed_force_law", "wave_report",
    "section_energy", "interface_transfer", "trapped_energy",
    "KernelParams",
    "Material", "STEEL",
    "QUANTITIES", "Scene", "Striker",
    "RunConfig", "load_run_config", "run_from_config", "plot_dataset", "plot_bead", "plot_spacetime",
    "ScalingExponents", "scaling_exponents", "chain_exponent", "scaled_scene", "ScaledRun", "rescale",
    "rescale_dataset",
    "LambdaSweep", "lambda_sweep", "CollapseResidual", "collapse_residual", "ExponentFit", "fit_exponents",
    "loading_ratio",
    "bca_validity", "linear_validity",
    "MethodInfo", "available_methods", "solve", "SuspectResultWarning",
    "overlap_validity", "OverlapValidity", "ContactValidityWarning",
    "sweep", "open_sweep", "unstack_grid", "SweepSpec", "SweepResult", "load_sweep_config",
    "SolverStats", "Trajectory",
    "PROGRAM_UNITS", "SI", "UnitSystem",
    "ViscoelasticHertz", "Dashpot", "HuntCrossley",
    "RESTITUTION_C1", "RESTITUTION_C2", "viscoelastic_epsilon", "restitution_series", "dimensionless_damping",
    "damping_ratio", "dashpot_restitution", "dimensionless_restitution", "clipping_gain", "damping_for_restitution",
    "ErrorEstimate", "verify", "PerturbationGrowth", "perturbation_growth",
]
