"""Periodic steady state: ``[time] end = "stationary"`` (issue 7).

The response of the gear pair to a periodic mesh (stiffness, and in cases A, B, D the loading,
all of period ``t_p = 2 pi / Omega_h``) forgets its initial PDF and tends to a *periodic* PDF,
``p(x, t + t_p) = p(x, t)``; in case C the noise in the mesh frequency spreads the phase of the
loading, and the PDF tends to one that only the stiffness still makes periodic. Either way the
PDF *sampled once per mesh period*, ``p_n = p(., n t_p)``, converges, and the run stops at the
first period ``N`` whose change

    Delta_n = int int |p_n(x1, x2) - p_{n-1}(x1, x2)| dx1 dx2      (trapezoid on the grid,
                                                                    gearpi.analysis.l1_distance)

of the joint (x1, x2) PDF is small:

* **PI**: ``Delta_N < tol`` (``[time] tol``, default 1e-4);
* **MCS**: the histogram's ``Delta_n`` never falls below its sampling noise. The run stops
  at the first ``N`` with both

      Delta_N <= noise_N + tol                  (the period-to-period change is noise), and
      D_N = || p_N - p_{floor(N/2)} ||_1 <= DRIFT_MARGIN noise_N + tol
                                              (no drift over the second half of the run),

  where ``noise_N`` = :func:`gearpi.analysis.sampling_l1` ``(p_N, n, x1, x2, n_other=n)`` is
  the expected L1 distance between two *independent* histograms of ``n`` samples of the law
  ``p_N`` (plug-in). The first test alone is blind to slow modes: in the paper's case A the
  noise-driven hopping between the two coexisting attractors relaxes by ~1.2 % per period, a
  per-period change far below the histogram noise, so it passed at period 14 (1e5 samples)
  while the drift ``D_n`` kept growing from 1.3 to 2.0 noise levels up to period 60 and PI's
  P(contact) moved from 0.17 to 0.37 (measured). At stationarity ``p_N`` and ``p_{N/2}`` are
  all but independent, so ``D_N`` sits at the noise level: measured ``D_N / noise_N`` in
  [0.93, 1.09] (mean 1.04: the plug-in noise runs ~4 % low on sparse bins) on the linear model
  past its transient, hence :data:`DRIFT_MARGIN`. With few samples ``noise_N`` is large and
  the run stops early: the MCS cannot resolve the transient then (``stationary_noise`` says
  so).

At most ``[time] max_periods`` periods (default 500: the slow mode above needs ~360 periods
to bring PI's per-period change to 1e-4, measured on a 71 x 51 x 17 grid) are run; a run that
reaches them without meeting the criterion still returns its last PDF, marked
``stationary_converged = 0``, with a :class:`StationaryWarning` (and the line in the result's
``warnings`` attribute, printed by the CLI): raise ``time.max_periods``, or ``time.tol`` if
the change has levelled off. PI's per-period change also contains the probability lost through
the grid's faces in the period (``stationary_mass``): above ``tol`` the test cannot be met,
and the warning says to widen the grid. With a slow mode of per-period ratio ``rho`` the PDF
may still be up to ``tol / (1 - rho)`` from its limit when PI stops (``rho = 0.988`` in case A:
``8e-3`` for ``tol = 1e-4``).

**Saved**: the final mesh period only, at ``[time] save_phases = k`` phases: ``k = 1`` (default)
the final period sample ``N t_p`` (one save time, so sweeps stack), ``k > 1`` the ``k + 1``
times ``(N - 1) t_p + j t_p / k``, ``j = 0 .. k``, one whole period of the periodic PDF (so the
period-averaged crossing counts, :func:`gearpi.reliability.events_per_period`, can be formed).
PI keeps no more saves than that in memory, MCS also the joint histograms of the period
samples ``floor(N/2) .. N`` (for ``D_N``) and every sample's state. Added to the
result: ``stationary_change(period)``, ``Delta_n`` for ``n = 1 .. N`` (MCS also
``stationary_noise(period)`` and ``stationary_drift(period)``, ``D_n``),
``stationary_mass(period)`` (the mass on the grid at ``n t_p``: a PI run losing more than
``tol`` per period through the faces can never meet its test, and the warning says so), and
the attributes ``stationary_periods = N``,
``stationary_converged`` (1/0), ``stationary_tol``, ``stationary_max_periods``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from .config import STATIONARY
from .errors import CheckpointRefused, StationaryWarning
from .problem import SteadyOptions

#: MCS: the half-run drift D_N may exceed the plug-in noise estimate by this factor (module
#: docstring: D/noise measured 0.93-1.09 at stationarity, so 1.15 passes there, while a drift
#: that raises D by more than 15 % of the noise level is caught)
DRIFT_MARGIN = 1.15


@dataclass
class Convergence:
    """The per-period test of a stationary run (module docstring): feed it each period's
    change (and, for MCS, its noise level and half-run drift) with :meth:`check`; it says
    when to stop."""

    tol: float
    max_periods: int
    method: str
    changes: list[float] = field(default_factory=list)
    noises: list[float] = field(default_factory=list)
    drifts: list[float] = field(default_factory=list)
    masses: list[float] = field(default_factory=list)
    converged: bool = False
    #: what ``changes`` measure (PI with ``[first_passage]``: the survival's decay rate)
    quantity: str = "L1 change of the joint (x1, x2) PDF per period"

    @classmethod
    def of(cls, steady: SteadyOptions | None, method: str) -> Convergence:
        """The test of ``steady`` (:attr:`gearpi.problem.Problem.steady`) for ``method``
        ("pi" or "mcs"); ValueError for None (a run to a numeric end).

        Parameters
        ----------
        steady : SteadyOptions or None
            The stationary settings (``tol``, ``max_periods``).
        method : {"pi", "mcs"}
            The method whose test applies.

        Returns
        -------
        Convergence
            A test with no period recorded.

        Raises
        ------
        ValueError
            ``steady`` is None.
        """
        if steady is None:
            raise ValueError(f'time.end: a number, not "{STATIONARY}"')
        return cls(steady.tol, steady.max_periods, method)

    @property
    def periods(self) -> int:
        """Periods run so far (= period samples compared)."""
        return len(self.changes)

    def check(self, change: float, mass: float, noise: float = 0.0,
              drift: float = 0.0) -> bool:
        """Record period ``n = periods + 1`` (``mass``: on the grid at ``n t_p``); True when
        the run should stop (met, or the cap).

        Parameters
        ----------
        change : float
            L1 change of the joint (x1, x2) PDF from the previous period sample.
        mass : float
            Probability on the grid at ``n t_p``.
        noise : float
            MCS: the L1 expected from sampling noise alone (0 for PI).
        drift : float
            MCS: the L1 distance between the period samples ``n`` and ``floor(n / 2)``.

        Returns
        -------
        bool
            True when converged or at ``max_periods``.
        """
        self.changes.append(float(change))
        self.masses.append(float(mass))
        self.noises.append(float(noise))
        self.drifts.append(float(drift))
        if self.method == "pi":
            self.converged = bool(change < self.tol)
        else:
            self.converged = bool(change <= noise + self.tol
                                  and drift <= DRIFT_MARGIN * noise + self.tol)
        return self.converged or self.periods >= self.max_periods

    def message(self) -> str:
        """One line: how the run ended (the CLI prints it; a warning when not converged).

        Returns
        -------
        str
            The line (starting with ``"warning: "`` when not converged).
        """
        last = self.changes[-1] if self.changes else float("nan")
        if self.method == "mcs":
            noise = (f" + sampling noise {self.noises[-1]:.3g}, drift over the last half "
                     f"{self.drifts[-1]:.3g}")
        else:
            noise = ""
        if self.converged:
            op = "<" if self.method == "pi" else "<="
            return (f"stationary after {self.periods} mesh periods: {self.quantity} "
                    f"{last:.3g} {op} tol {self.tol:g}{noise}")
        hint = "raise time.max_periods (or time.tol if the change has levelled off)"
        lost = (self.masses[-2] - self.masses[-1]) if self.periods >= 2 else 0.0
        if self.method == "pi" and lost > 0.5 * self.tol:
            hint = (f"{lost:.3g} of it is probability lost through the grid's faces per period:"
                    " widen [grid] (or raise time.tol)")
        return (f"warning: not stationary after time.max_periods = {self.max_periods} mesh "
                f"periods: {self.quantity} still {last:.3g} > tol {self.tol:g}{noise}; "
                f"{hint}")

    def annotate(self, ds: xr.Dataset) -> xr.Dataset:
        """``ds`` with the convergence history and attributes (module docstring); warns
        (:class:`StationaryWarning`) when not converged.

        Parameters
        ----------
        ds : xarray.Dataset
            The run's result.

        Returns
        -------
        xarray.Dataset
            A copy with the coordinate ``period`` (n,), ``stationary_change`` and
            ``stationary_mass`` (and, for MCS, ``stationary_noise``, ``stationary_drift``),
            all dimensionless, and the ``stationary_*`` attributes.

        Warns
        -----
        gearpi.errors.StationaryWarning
            Not converged.
        """
        period = np.arange(1, self.periods + 1)
        ds = ds.assign_coords(period=("period", period))
        ds["period"].attrs["long_name"] = "mesh period n (the period sample at n t_p)"
        ds["stationary_change"] = ("period", np.asarray(self.changes))
        ds["stationary_change"].attrs.update(
            long_name=f"{self.quantity}, from the period sample n - 1 to n", units="1")
        ds["stationary_mass"] = ("period", np.asarray(self.masses))
        ds["stationary_mass"].attrs.update(long_name="probability mass on the grid at the "
                                           "period sample n", units="1")
        if self.method == "mcs":
            ds["stationary_noise"] = ("period", np.asarray(self.noises))
            ds["stationary_noise"].attrs.update(
                long_name="expected L1 between two independent histograms of n_samples at "
                          "the period sample n (sampling_l1)", units="1")
            ds["stationary_drift"] = ("period", np.asarray(self.drifts))
            ds["stationary_drift"].attrs.update(
                long_name="L1 distance of the joint (x1, x2) PDF at the period samples n and "
                          "floor(n / 2)", units="1")
        ds.attrs.update(stationary_periods=self.periods, stationary_converged=int(self.converged),
                        stationary_tol=self.tol, stationary_max_periods=self.max_periods,
                        stationary_message=self.message())
        if not self.converged:
            old = ds.attrs.get("warnings")
            ds.attrs["warnings"] = "\n".join(filter(None, [old, self.message()]))
            warnings.warn(self.message().removeprefix("warning: "), StationaryWarning,
                          stacklevel=3)
        return ds


def phase_index(t: float, t_p: float, k: int) -> int:
    """The save instant ``t`` (model time) as ``j`` in ``t = j t_p / k`` (a period sample
    when ``j % k == 0``).

    Parameters
    ----------
    t : float
        The instant, model time (units of ``1/omega_n``).
    t_p : float
        The mesh period, model time.
    k : int
        Save instants per mesh period.

    Returns
    -------
    int
        ``j``, rounded to the nearest integer.
    """
    return int(round(t * k / t_p))


def final_period(ds: xr.Dataset, k: int) -> xr.Dataset:
    """The saves of ``ds`` kept by a stationary run: its last one (``k = 1``) or its last
    ``k + 1`` (one whole period).

    Parameters
    ----------
    ds : xarray.Dataset
        A result along ``time``.
    k : int
        Save instants per mesh period.

    Returns
    -------
    xarray.Dataset
        The last ``1`` or ``k + 1`` saves.
    """
    keep = 1 if k == 1 else k + 1
    return ds.isel(time=slice(max(ds.sizes["time"] - keep, 0), None))


def refuse_checkpoint(checkpoint) -> None:
    """:class:`~gearpi.checkpoint.CheckpointRefused` for a checkpoint folder (PI and MCS
    stationary runs: their convergence history is not part of the saved state).

    Parameters
    ----------
    checkpoint : gearpi.checkpoint.Checkpointer or None
        The run's checkpointer; one with a ``folder`` is refused.

    Raises
    ------
    gearpi.errors.CheckpointRefused
        A checkpoint folder is given.
    """
    if checkpoint is not None and getattr(checkpoint, "folder", None) is not None:
        raise CheckpointRefused(f'checkpoint error: --checkpoint with time.end = "{STATIONARY}"'
                                " is not supported yet; run without it")
