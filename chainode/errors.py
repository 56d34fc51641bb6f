"""Exceptions raised by chainode.

Every message starts with the name of the argument or condition it is about and,
where there is one, says what would be accepted instead.
"""

from __future__ import annotations

__all__ = ["ChainodeError", "InputError", "SolverError", "DataError", "WriteError", "SuspectResultWarning"]


class ChainodeError(Exception):
    """Base class of every exception chainode raises on purpose."""


class InputError(ChainodeError, ValueError):
    """An argument has a value chainode cannot use.

    Subclasses :class:`ValueError`, so ``except ValueError`` catches it too. The
    message is ``"<argument>: <what is wrong, and the fix>"``.

    Examples
    --------
    >>> e = InputError("t_end: must be > t_start")
    >>> e.argument, str(e.about("scene.t_end"))
    ('t_end', 'scene.t_end: must be > t_start')
    """

    @property
    def argument(self) -> str:
        """The name of the argument the error is about (the message up to its first colon)."""
        head, sep, _ = str(self).partition(": ")
        return head if sep else ""

    def about(self, name: str) -> InputError:
        """The same error, about the argument as its caller calls it (``name``)."""
        text = str(self)
        reason = text[len(self.argument) + 2:] if self.argument else text
        return type(self)(f"{name}: {reason}")


class SolverError(ChainodeError, RuntimeError):
    """An integration did not reach the end of its time window.

    Attributes
    ----------
    status : int
        Backend-specific status code (negative for a failure).
    t_reached : float
        Last time the solver reached, in seconds.
    trajectory : object or None
        The partial :class:`~chainode.Trajectory` (NaN-padded past ``t_reached``).
    """

    def __init__(self, message: str, *, status: int = -1, t_reached: float = float("nan"),
                 trajectory: object | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.t_reached = t_reached
        self.trajectory = trajectory


class DataError(ChainodeError, ValueError):
    """A file or dataset is not a valid chainode dataset."""


class WriteError(ChainodeError, OSError):
    """A file could not be written (disk full, a file-size limit, permissions, a failing file system).

    The message names the file. Writes are atomic, so the target is left as it was
    (the old file, or none). Subclasses :class:`OSError`.
    """


class SuspectResultWarning(UserWarning):
    """A solver reported success but the result fails one of its own checks.

    The energy balance (``solve(..., energy_bound=...)``), a requested global error
    estimate (``verify=``) or the contact laws' range of validity (``strain_bound=``).
    """
