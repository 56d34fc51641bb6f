"""The one list of integration methods that the cross-solver suite validates.

To validate a new backend, add one :class:`MethodCase` to :data:`METHODS` (the suite
also fails while a registered method is missing from the list). Adaptive methods give
``rtol``; fixed-step methods give ``dt_per_contact_time``, the step as a fraction of the
shortest two-body contact time of the scene (:func:`contact_time`), so one setting
serves every scene.

``max_error`` is the allowed ``max |x − x_ref| / max |x_ref|`` over all output times and
beads on the container, with headroom over what the method achieves (measured errors
are in the comment of each entry); the other scenes, which do not amplify errors, are
held to a tenth of it (``test_cross_solver.SCENE_BOUND``). ``max_duration`` shortens the scenes for
slow methods: they run over ``min(T, max_duration × contact_time)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import chainode as cn

__all__ = ["MethodCase", "METHODS", "contact_time", "case_options", "case_scene", "check_dissipative_run"]


@dataclass(frozen=True)
class MethodCase:
    """How one method is run and judged in the cross-solver suite.

    Attributes
    ----------
    name : str
        The method name given to :func:`chainode.solve`.
    rtol : float or None
        Relative tolerance (adaptive methods).
    dt_per_contact_time : float or None
        Fixed step as a fraction of :func:`contact_time` (fixed-step methods).
    max_error : float
        Allowed relative displacement error against the reference.
    max_duration : float or None
        Integrate at most this many contact times of the scene (slow methods).
    options : dict
        Further options for :func:`chainode.solve`.
    """

    name: str
    rtol: float | None = 1e-8
    dt_per_contact_time: float | None = None
    max_error: float = 1e-4
    max_duration: float | None = None
    options: dict = field(default_factory=dict)


METHODS: list[MethodCase] = [
    # The container (T = 2) amplifies errors ~100x (DESIGN section 1); it sets the tolerances.
    # Comments: measured error on the container / worst on the three other scenes.
    MethodCase("DOP853", rtol=1e-11),                               # 4e-6 / 2e-8
    MethodCase("RK45", rtol=1e-10),                                 # 5e-6 / 4e-8
    MethodCase("LSODA", rtol=1e-9),                                 # 8e-7 / 2e-7
    MethodCase("Radau", rtol=1e-8, max_duration=12.0),             # 1e-8 / 3e-8 (Python-heavy: short windows)
    MethodCase("cvode-adams", rtol=1e-10),                          # 2e-6 / 9e-8
    MethodCase("cvode-bdf", rtol=1e-11),                            # 5e-6 / 3e-8
    MethodCase("dp5", rtol=1e-10),                                  # 6e-6 / 1e-7
    MethodCase("verlet", rtol=None, dt_per_contact_time=1.5e-4),    # 1e-5 / 2e-7 (second order: error ~ dt^2)
]


def contact_time(scene: cn.Scene) -> float:
    """The shortest two-body contact time (s) of the scene's bead–bead contacts.

    Each contact is taken as a free collision at the scene's largest initial speed
    (:func:`chainode.two_body_collision`): the time scale of the wave's fastest events.
    """
    ch = scene.model_chain
    v = float(np.max(np.abs(scene.initial_state()[1::2])))
    return min(cn.two_body_collision(ch.mass[c], ch.mass[c + 1], ch.k[c], ch.p[c], v)["contact_time"]
               for c in range(ch.n_contacts))


def case_scene(case: MethodCase, scene: cn.Scene) -> cn.Scene:
    """``scene``, shortened for a case with ``max_duration`` (its output times kept up to there)."""
    if case.max_duration is None:
        return scene
    t_end = min(scene.t_end, scene.t_start + case.max_duration * contact_time(scene))
    if t_end >= scene.t_end:
        return scene
    t = scene.times[scene.times <= t_end]
    return scene.with_(t_end=float(t[-1]), t_out=t, n_out=t.size)


def case_options(case: MethodCase, scene: cn.Scene) -> dict:
    """Keyword arguments of :func:`chainode.solve` for ``case`` on ``scene``."""
    kw = dict(case.options)
    if case.rtol is not None:
        kw["rtol"] = case.rtol
    if case.dt_per_contact_time is not None:
        kw["dt"] = case.dt_per_contact_time * contact_time(scene)
    return kw


def check_dissipative_run(case: MethodCase, scene: cn.Scene, ref: cn.Trajectory, *, min_loss: float,
                          loss_tol: float, balance: float = 1e-5) -> None:
    """Run ``case`` on the dissipative ``scene`` and hold it to the reference ``ref``.

    The scene must lose at least ``min_loss`` of its energy; the run's energy balance must
    hold to ``balance`` (not suspect), its dissipated work agree with the reference's to
    ``loss_tol`` of the initial energy, its displacements to a tenth of ``case.max_error``.
    """
    scene = case_scene(case, scene)
    traj = cn.solve(scene, method=case.name, **case_options(case, scene))
    n = traj.time.size
    lost = ref.dissipated[n - 1] / ref.energy[0]
    assert min_loss < lost < 0.95, lost                              # the scene does dissipate
    assert traj.energy_error < balance and not traj.stats.suspect, traj.energy_error
    assert abs(traj.dissipated[-1] / ref.energy[0] - lost) < loss_tol
    err = np.max(np.abs(traj.displacement - ref.displacement[:n])) / np.max(np.abs(ref.displacement[:n]))
    assert err < case.max_error / 10, err
