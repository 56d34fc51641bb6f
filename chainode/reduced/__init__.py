"""Reduced models: methods of :func:`chainode.solve` that model less than the full chain.

- ``method='bca'`` (:mod:`chainode.reduced.bca`): the binary-collision approximation, a
  sequence of exact two-body collisions, one contact at a time (unloaded chains;
  good on strongly tapered chains).
- ``method='linear'`` (:mod:`chainode.reduced.linear`): the linearised precompressed
  chain, solved exactly through its normal modes (good when ``δ0/δ_dyn`` is large).

Both return an ordinary :class:`~chainode.Trajectory`, so datasets, files, plots and
sweeps take them as they take any solver. :mod:`chainode.reduced.validity` measures
where each may stand in for the full solve.
"""

from . import bca, linear  # noqa: F401  (registers the methods 'bca' and 'linear')
from .validity import bca_validity, linear_validity, valid_range

__all__ = ["bca_validity", "linear_validity", "valid_range"]
