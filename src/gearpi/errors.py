"""Every exception and warning gearpi raises for its user, in one module (issue 16).

``str(err)`` is one line saying what to change; the CLI prints it and exits with the code of
its kind: 2 :class:`InputError` (a config, a sweep, a result file or a checkpoint the run
cannot use), 3 :class:`GuardError` (a run a guard refused), 1 :class:`CheckpointError` (a
checkpoint that cannot be written or read), ``128 + signal`` :class:`Interrupted`. Catch
:class:`GearpiError` for all of them.

The names of earlier versions stay importable where they were: ``ConfigError`` (also
:mod:`gearpi.config`), ``SweepError`` (:mod:`gearpi.sweep`), ``UnitsError``
(:mod:`gearpi.units`) and ``ResultError`` (:mod:`gearpi.io`) are :class:`InputError`;
``LossError`` (:mod:`gearpi.guards`) is :class:`GuardError`.
"""

from __future__ import annotations

import signal
from pathlib import Path

__all__ = [
    "GearpiError",
    "InputError",
    "ConfigError",
    "SweepError",
    "UnitsError",
    "ResultError",
    "GuardError",
    "LossError",
    "CheckpointError",
    "CheckpointRefused",
    "Interrupted",
    "PlausibilityWarning",
    "StationaryWarning",
]


class GearpiError(Exception):
    """The base of gearpi's errors; ``str(err)`` is one line for the user."""


class InputError(GearpiError, ValueError):
    """Input gearpi cannot use: an invalid configuration or sweep, a result file that cannot
    be read as a gearpi result or shown in physical units."""


#: an invalid configuration (:func:`gearpi.config.load_config`)
ConfigError = InputError
#: bad sweep input (:func:`gearpi.sweep.sweep_points`)
SweepError = InputError
#: a result that cannot be shown in physical units (:mod:`gearpi.units`)
UnitsError = InputError
#: a file that cannot be read as a gearpi result (:func:`gearpi.io.read_result`)
ResultError = InputError


class GuardError(GearpiError, RuntimeError):
    """A run stopped by a guard (:mod:`gearpi.guards`).

    Parameters
    ----------
    message : str
        One line: what the guard found and what to change.
    figures : dict, optional
        The guard's numbers (name -> float or str), e.g. the face, the probability it lost
        and the limit; a refused run's status carries them (:func:`gearpi.api.status_of`).
    resumable : bool
        The state is still sound (a loss above the limit): the checkpoint control writes a
        checkpoint before the error leaves the run (``--resume --allow-loss`` continues it).
    """

    def __init__(self, message: str, figures: dict | None = None, resumable: bool = False):
        super().__init__(message)
        self.figures = dict(figures or {})
        self.resumable = resumable


#: a loss above the hard limit: a :class:`GuardError` with ``resumable = True``
LossError = GuardError


class CheckpointError(GearpiError, RuntimeError):
    """A checkpoint that cannot be written or read (:mod:`gearpi.checkpoint`)."""


class CheckpointRefused(CheckpointError, InputError):
    """A checkpoint of another run (config, method, version, format) or a damaged one: the
    user's input (``--resume`` with it), so an :class:`InputError` as well."""


class Interrupted(GearpiError):  # noqa: N818 - a control-flow signal, not an error
    """The run was stopped by a signal after writing a final checkpoint (if it had a folder).

    Parameters
    ----------
    signum : int
        The signal.
    saved : Path or None
        The checkpoint written, None without a folder.
    """

    def __init__(self, signum: int, saved: Path | None):
        self.signum, self.saved = signum, saved
        where = f"checkpoint {saved}" if saved else "no checkpoint (no --checkpoint DIR)"
        super().__init__(f"interrupted by {signal.Signals(signum).name}: {where}")

    @property
    def exit_code(self) -> int:
        """Shell convention: 128 + signal number (SIGINT 130, SIGTERM 143)."""
        return 128 + self.signum


class PlausibilityWarning(UserWarning):
    """SI input that is valid but implausible for a gear pair, most likely a unit mistake
    (:meth:`gearpi.model.physical.GearPhysical.plausibility`)."""


class StationaryWarning(UserWarning):
    """A stationary run that reached ``[time] max_periods`` without meeting its criterion."""
