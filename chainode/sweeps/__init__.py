"""Parameter sweeps: many scenes through any :class:`concurrent.futures.Executor`.

One concept a module: :mod:`~chainode.sweeps.spec` (what a sweep computes, its TOML
configuration), :mod:`~chainode.sweeps.worker` (what a worker runs for one block),
:mod:`~chainode.sweeps.executors` (where blocks run), :mod:`~chainode.sweeps.store`
(the sweep folder, its block files, reading them back), :mod:`~chainode.sweeps.run`
(:func:`sweep` itself) and :mod:`~chainode.sweeps.report` (what the command line
prints). The parameters of a point are the parameter language of
:mod:`chainode.params`, shared with run configurations.
"""

from ..params import PARAMETERS, SOLVER_KEYS, Parameter, resolve_params, scene_from_params, solver_settings
from .report import describe_sweep, run_sweep_command
from .run import SweepResult, sweep
from .spec import SweepSpec, load_sweep_config
from .store import lam_dataset, open_sweep, unstack_grid

__all__ = [
    "PARAMETERS", "SOLVER_KEYS", "Parameter", "SweepSpec", "SweepResult",
    "scene_from_params", "solver_settings", "resolve_params", "sweep", "open_sweep", "load_sweep_config",
    "run_sweep_command", "describe_sweep", "lam_dataset", "unstack_grid",
]
