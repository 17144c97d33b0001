"""Run configuration: a TOML file validated by pydantic (the docs' configuration reference).

Unknown keys, wrong types, NaN/inf and out-of-range values are errors. :func:`load_config`
raises :class:`ConfigError`, whose message is ONE line naming the key, the value and what is
allowed; the CLI prints it and exits with code 2.

Times (``[time] end, save`` and ``[pi]``/``[mcs]`` ``dt``) are in mesh periods
``t_p = 2 pi / Omega_h`` when ``[time] unit = "periods"`` (the default), else model time.
"""

from __future__ import annotations

import math
import tomllib
from itertools import pairwise
from numbers import Real
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from .defaults import (
    CASE_C_CHAIN,
    CASE_C_GRADED,
    CASE_C_STEP_DIVISOR,
    FORCING_CHAIN,
    PHASE_CASE_PI_DEFAULTS,
    active_threshold_default,
    case_c_phase_max,
    case_c_steps_per_period,
    long_step,
    long_step_substeps,
)
from .errors import ConfigError
from .model import GearModel, NoiseFilter, Stiffness, filter_preset
from .model.physical import GearPhysical, TorqueNoise
from .model.presets import FILTER_PRESETS
from .tolerances import SAME_INSTANT_RTOL

#: relative tolerance under which two instants of a schedule are taken as one
MERGE_RTOL = SAME_INSTANT_RTOL


def _holds_bool(value) -> bool:
    """``value`` is a boolean (Python's or numpy's), or a list holding one."""
    if isinstance(value, list | tuple):
        return any(_holds_bool(v) for v in value)
    return isinstance(value, bool | np.bool_)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value, info):
        """pydantic's lax mode reads ``true`` as 1: refuse a boolean where no bool is allowed
        (numpy numbers are accepted as numbers)."""
        if _holds_bool(value) and "bool" not in str(cls.model_fields[info.field_name]
                                                    .annotation):
            raise ValueError("a boolean is not allowed here; give a number")
        return value


Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class StiffnessConfig(_Section):
    """``kind = "square"`` (eq. 22: ``low`` then ``high``, each for half a period by default),
    ``"constant"`` (``value``), ``"harmonic"`` (``mean (1 + eps cos(Omega_h t))``) or
    ``"table"`` (``phase`` in fractions of a period, ``values``, ``interpolation``)."""

    kind: Literal["square", "constant", "harmonic", "table"] = "square"
    low: Pos = 0.8
    high: Pos = 1.2
    duty: Annotated[float, Field(gt=0, lt=1)] = 0.5
    value: Pos = 1.0
    mean: Pos = 1.0
    eps: Annotated[float, Field(ge=0, lt=1)] = 0.2
    phase: list[Annotated[float, Field(ge=0, lt=1)]] = [0.0, 0.5]
    values: list[Pos] = [0.8, 1.2]
    interpolation: Literal["constant", "linear"] = "constant"

    @model_validator(mode="after")
    def _table(self):
        if self.kind == "table":
            if len(self.phase) != len(self.values) or not self.phase:
                raise ValueError("phase and values must have the same, non-zero length")
            if self.phase[0] != 0.0 or any(b <= a for a, b in pairwise(self.phase)):
                raise ValueError("phase must start at 0 and increase strictly")
        return self

    def build(self) -> Stiffness:
        """The stiffness law of this section.

        Returns
        -------
        gearpi.model.Stiffness
            The law (dimensionless stiffness; table phases in fractions of the mesh period).
        """
        if self.kind == "square":
            return Stiffness.square(self.low, self.high, self.duty)
        if self.kind == "constant":
            return Stiffness.constant(self.value)
        if self.kind == "harmonic":
            return Stiffness.harmonic(self.mean, self.eps)
        return Stiffness.table(self.phase, self.values, self.interpolation)


class BacklashConfig(_Section):
    enabled: bool = True


class ModelConfig(_Section):
    zeta: NonNeg = 0.05
    F_m: float = 0.3
    F_ah: float = 0.1
    Omega_h: Pos = 0.65
    excitation: Literal["force", "transmission_error"] = "force"
    case: Literal["A", "B", "C", "D"] = "A"
    noise_intensity: NonNeg = 0.05
    stiffness: StiffnessConfig = StiffnessConfig()
    backlash: BacklashConfig = BacklashConfig()

    def build(self) -> GearModel:
        """The dimensionless gear model of this section.

        Returns
        -------
        gearpi.model.GearModel
            The model (``zeta``, ``F_m``, ``F_ah``, ``Omega_h`` dimensionless).
        """
        return GearModel(
            zeta=self.zeta, F_m=self.F_m, F_ah=self.F_ah, Omega_h=self.Omega_h,
            case=self.case, excitation=self.excitation, noise_intensity=self.noise_intensity,
            stiffness=self.stiffness.build(), backlash=self.backlash.enabled,
        )


class NoiseConfig(_Section):
    """Either ``preset`` (one of F1-F3, F_alpha1-3, F_beta1-3) or ``kind`` with its numbers
    (``preset = "none"``, or no preset, uses ``kind``)."""

    preset: Literal[(*FILTER_PRESETS, "none")] | None = None  # type: ignore[valid-type]
    kind: Literal["white", "first_order", "second_order"] = "first_order"
    alpha: Pos = 1.0
    beta: Pos = 0.5
    gamma: NonNeg = math.sqrt(2.0)

    def build(self) -> NoiseFilter:
        """The noise model of this section (the preset if one is named).

        Returns
        -------
        gearpi.model.NoiseFilter
            The filter, or white noise.
        """
        if self.preset not in (None, "none"):
            return filter_preset(self.preset)
        if self.kind == "white":
            return NoiseFilter.white()
        return NoiseFilter(self.kind, self.alpha, self.beta, self.gamma)


class InitialConfig(_Section):
    """Gaussian initial PDF of ``(x1, x2)``, eq. (20); filter states start stationary."""

    mean: tuple[float, float] = (0.0, 0.0)
    std: tuple[Pos, Pos] = (0.5, 0.25)


#: ``[time] end`` value of a run to the periodic steady state
STATIONARY = "stationary"
#: defaults filled in with ``end = "stationary"`` (and stored in the result's config): L1
#: change of the joint (x1, x2) PDF per mesh period under which it counts as stationary; most
#: periods run (the paper's case A needs ~360, gearpi.stationary); saves in the final period
STATIONARY_DEFAULTS = {"tol": 1e-4, "max_periods": 500, "save_phases": 1}
#: keys that only ``end = "stationary"`` uses
_STATIONARY_KEYS = tuple(STATIONARY_DEFAULTS)


class TimeConfig(_Section):
    """``end``: the final time (a number >= 0, in ``unit``), or ``"stationary"``: run until the
    joint (x1, x2) PDF sampled once per mesh period changes by less than ``tol`` (L1) from one
    period to the next (MCS: by less than its sampling noise plus ``tol``), at most
    ``max_periods`` periods; the result then holds the final mesh period at ``save_phases``
    equally spaced phases (:mod:`gearpi.stationary`). ``save`` is for a numeric ``end`` only,
    ``tol``, ``max_periods``, ``save_phases`` for ``"stationary"`` only."""

    end: float | Literal["stationary"] = 10.0
    save: list[NonNeg] | None = None
    unit: Literal["periods", "time"] = "periods"
    tol: Pos | None = None
    max_periods: Annotated[int, Field(ge=1, le=100_000)] | None = None
    save_phases: Annotated[int, Field(ge=1, le=1000)] | None = None

    @model_validator(mode="before")
    @classmethod
    def _stationary_defaults(cls, data):
        """Fill the defaults of the stationary keys when ``end = "stationary"`` (so the stored
        config names them; with a numeric end they stay None and are not written)."""
        if isinstance(data, dict) and data.get("end") == STATIONARY:
            data = {**STATIONARY_DEFAULTS, **data}
        return data

    @field_validator("end", mode="before")
    @classmethod
    def _end(cls, v):
        if v == STATIONARY:
            return v
        if isinstance(v, bool | np.bool_) or not isinstance(v, Real) or not math.isfinite(v) \
                or v < 0:
            raise ValueError(f'allowed: a number >= 0 (in time.unit), or "{STATIONARY}"')
        return float(v)

    @field_validator("save")
    @classmethod
    def _save_numeric_end(cls, v, info):
        if v is not None and info.data.get("end") == STATIONARY:
            raise ValueError(f'not allowed with time.end = "{STATIONARY}", whose result holds '
                             "the final mesh period; use time.save_phases for phases in it")
        return v

    @field_validator(*_STATIONARY_KEYS)
    @classmethod
    def _stationary_only(cls, v, info):
        end = info.data.get("end", STATIONARY)
        if v is not None and end != STATIONARY:
            raise ValueError(f'applies to time.end = "{STATIONARY}" only (now time.end = '
                             f"{end!r}); remove it")
        return v

    @property
    def stationary(self) -> bool:
        """Whether ``end = "stationary"`` (run until the periodic response is reached)."""
        return self.end == STATIONARY

    @model_validator(mode="after")
    def _save(self):
        if self.save is not None and not self.stationary:
            if any(s > self.end for s in self.save):
                raise ValueError(f"save times must lie in [0, end = {self.end}]")
            if any(b <= a for a, b in pairwise(self.save)):
                raise ValueError("save times must increase strictly")
        return self


class AxisConfig(_Section):
    """One axis; a key left out takes its default (:func:`gearpi.grid.resolve_grid`)."""

    min: float | None = None
    max: float | None = None
    n: Annotated[int, Field(ge=4)] | None = None  # cubic B-splines need at least 4 nodes

    @model_validator(mode="after")
    def _bounds(self):
        if self.min is not None and self.max is not None and not self.min < self.max:
            raise ValueError(f"min ({self.min}) must be smaller than max ({self.max})")
        return self


class GridConfig(_Section):
    """Axes not given get defaults from the initial PDF, the attractors and the filter."""

    x1: AxisConfig | None = None
    x2: AxisConfig | None = None
    x3: AxisConfig | None = None
    x4: AxisConfig | None = None


class PIConfig(_Section):
    """Path integration: ``stepping`` fixed (``dt``), adaptive by eq. (21) (``dt_min`` ..
    ``dt_max``) or event (fixed steps, pullback split at ``x1 = +-1``); ``pullback`` inverts the
    RK4 gear step by one backward RK4 step or by Newton on the forward step; ``spline_order``
    is the degree of the B-splines interpolating in (x1, x2) (3 or 5); ``adapt_box``: the
    (x1, x2) grid follows the PDF's support inside the ``[grid]`` box, dropping at most
    ``box_tail`` of mass per side and axis when it shrinks (:mod:`gearpi.pi.box`);
    ``active_threshold``: compute only on tiles of (x1, x2) nodes: each step drops the
    smallest tiles holding together at most this fraction of the mass, unless within one
    step's reach of a tile kept, and books their mass as the loss ``dropped``
    (:mod:`gearpi.pi.active`; None or 0: the dense engine)."""

    stepping: Literal["fixed", "adaptive", "event"] = "fixed"
    pullback: Literal["backward", "newton"] = "backward"
    spline_order: Literal[3, 5] = 5
    adapt_box: bool = False
    box_tail: Annotated[float, Field(gt=0.0, lt=1e-3)] = 1e-9
    active_threshold: Annotated[float, Field(ge=0.0, lt=1e-2)] | None = None
    #: the fixed step; left out, t_p/50 where :func:`gearpi.defaults.long_step` applies (slow
    #: filters in cases A and B; second-order ones in case A, slow ones in case B) and case C's
    #: phase rule in case C
    dt: Pos = 0.01
    dt_max: Pos = 0.02
    dt_min: Pos = 0.002
    #: the chain's gear step X(dt) as this many RK4 steps of dt / substeps (F_s frozen over
    #: the step); 1: one RK4 step (issue 17, :mod:`gearpi.model.sde`)
    substeps: Annotated[int, Field(ge=1, le=64)] = 1
    #: how X(dt) sees the filter output over the step: "frozen" (the chain of
    #: :mod:`gearpi.model.sde`), "bridge" (case C) or "matched" (every case)
    #: (:func:`gearpi.model.sde.chain_factors`)
    chain: Literal["frozen", "bridge", "matched"] = "frozen"
    #: case C, fixed or event stepping: the step shortens through the run as the load phase
    #: asks, ``dt`` the longest (:func:`gearpi.defaults.case_c_graded_step`); case C's
    #: default where ``dt`` is not given. None (left out of the stored config) is false
    graded: bool | None = None

    @model_validator(mode="after")
    def _dts(self):
        if self.dt_min > self.dt_max:
            raise ValueError(f"dt_min ({self.dt_min}) must not exceed dt_max ({self.dt_max})")
        return self


class MCSConfig(_Section):
    n_samples: Annotated[int, Field(ge=1)] = 100_000
    scheme: Literal["rkm", "reference"] = "reference"
    # None: PI's schedule for "rkm", gearpi.problem.reference_step for "reference"
    dt: Pos | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    chunk_size: Annotated[int, Field(ge=1)] = 65_536


class FirstPassageConfig(_Section):
    """First-passage reliability (:mod:`gearpi.first_passage`, docs/first-passage.md):
    ``event = "contact_loss"`` (x1 crossing 1 downwards), ``"back_impact"`` (x1 reaching -1),
    ``"below"`` (x1 < ``level``) or ``"above"`` (x1 > ``level``)."""

    event: Literal["contact_loss", "back_impact", "below", "above"]
    level: float | None = None

    @model_validator(mode="after")
    def _level(self):
        if self.event in ("below", "above") and self.level is None:
            rel = "<" if self.event == "below" else ">"
            raise ValueError(f"event = {self.event!r} needs level = a number (x1 {rel} level)")
        if self.event in ("contact_loss", "back_impact") and self.level is not None:
            raise ValueError(f"event = {self.event!r} has its own level; leave level out "
                             "(or use event = 'below'/'above')")
        return self


class PhysicalConfig(_Section):
    """Physical gear data in SI units (paper Appendix, eqs. A5-A11; docs/physical.md), an
    alternative to the dimensionless ``[model]`` numbers: when present, the derived ``zeta,
    F_m, F_ah, Omega_h`` (with ``stiffness_variation``: ``[model.stiffness]``; with a torque
    noise: ``noise_intensity`` and ``[noise]``) fill ``[model]``. A ``[model]``/``[noise]``
    key given explicitly with another value is an error naming both keys."""

    I_g1: Pos  # kg m^2
    I_g2: Pos  # kg m^2
    d_g1: Pos  # m, base-circle diameter
    d_g2: Pos  # m
    k_hm: Pos  # N/m, mean mesh stiffness
    b: Pos  # m, half backlash
    T_g1m: float  # N m, mean pinion torque
    e_a: NonNeg  # m, amplitude of the static transmission error
    speed_rpm: Pos  # pinion speed, rev/min
    z_g1: Annotated[int, Field(ge=1)]  # pinion teeth
    c_h: NonNeg | None = None  # N s/m
    damping_ratio: NonNeg | None = None
    stiffness_variation: Annotated[float, Field(ge=0, lt=1)] | None = None
    noise_kind: Literal["white", "first_order", "second_order"] | None = None
    noise_torque_rms: Pos | None = None  # N m
    noise_torque_psd: Pos | None = None  # (N m)^2/Hz, one-sided
    noise_bandwidth: Pos | None = None  # Hz, half-power (first order: corner frequency)
    noise_centre: Pos | None = None  # Hz, PSD peak (second order)

    @model_validator(mode="after")
    def _consistent(self):
        if (self.c_h is None) == (self.damping_ratio is None):
            raise ValueError(f"give exactly one of c_h = {self.c_h!r} (N s/m) and "
                             f"damping_ratio = {self.damping_ratio!r}")
        keys = ("noise_torque_rms", "noise_torque_psd", "noise_bandwidth", "noise_centre")
        given = {k for k in keys if getattr(self, k) is not None}
        need = {None: set(), "white": {"noise_torque_psd"},
                "first_order": {"noise_bandwidth"},
                "second_order": {"noise_bandwidth", "noise_centre"}}[self.noise_kind]
        allowed = need | ({"noise_torque_rms", "noise_torque_psd"} if self.noise_kind
                          in ("first_order", "second_order") else set())
        kind = f"noise_kind = {self.noise_kind!r}"
        if need - given:
            raise ValueError(f"{kind} needs {', '.join(sorted(need - given))}")
        if given - allowed:
            raise ValueError(f"{', '.join(sorted(given - allowed))} not allowed with {kind}; "
                             f"allowed: {', '.join(sorted(allowed)) or 'none'}")
        if allowed - need and len(given & (allowed - need)) != 1:
            raise ValueError(f"{kind} needs exactly one of noise_torque_rms, noise_torque_psd")
        return self

    def build(self) -> GearPhysical:
        """The gear pair in SI units of this section.

        Returns
        -------
        gearpi.model.physical.GearPhysical
            The gear pair, with its torque noise when ``noise_kind`` is given.
        """
        noise = None
        if self.noise_kind is not None:
            noise = TorqueNoise(self.noise_kind, rms=self.noise_torque_rms,
                                psd=self.noise_torque_psd, bandwidth=self.noise_bandwidth,
                                centre=self.noise_centre)
        return GearPhysical(
            I_g1=self.I_g1, I_g2=self.I_g2, d_g1=self.d_g1, d_g2=self.d_g2, k_hm=self.k_hm,
            b=self.b, T_g1m=self.T_g1m, e_a=self.e_a, speed_rpm=self.speed_rpm,
            z_g1=self.z_g1, c_h=self.c_h, damping_ratio=self.damping_ratio,
            stiffness_variation=self.stiffness_variation, noise=noise)


def _explicit(section) -> dict:
    """The keys of a raw section (dict or model) the user gave, as a new dict."""
    if isinstance(section, BaseModel):
        return section.model_dump(exclude_unset=True)
    return dict(section) if isinstance(section, dict) else {}


def _merge(node: dict, where: str, key: str, value, source: str) -> None:
    """Set ``node[key] = value`` unless the user gave another value (then: one-line error)."""
    if key in node:
        given = node[key]
        same = (given == value if isinstance(value, str) else
                isinstance(given, int | float) and not isinstance(given, bool)
                and math.isclose(given, value, rel_tol=1e-12))  # repr round trip is exact
        if not same:
            shown = value if isinstance(value, str) else f"{value:.12g}"
            raise ValueError(f"{where}.{key} = {given!r} conflicts with {source}, which gives "
                             f"{key} = {shown}; give only one of them")
    node[key] = value


def _fill_from_physical(data: dict, phys: PhysicalConfig) -> dict:
    """``data`` with ``[model]`` (and ``[noise]``) filled from ``[physical]`` (a new dict)."""
    model = _explicit(data.get("model", {}))
    excitation = model.get("excitation", "force")
    if excitation not in ("force", "transmission_error"):
        return data  # reported with its key by the field validation
    dim = phys.build().dimensionless(excitation)
    damping = "physical.c_h" if phys.c_h is not None else "physical.damping_ratio"
    level = "physical.noise_torque_rms" if phys.noise_torque_rms else "physical.noise_torque_psd"
    sources = {"zeta": damping, "F_m": "physical.T_g1m", "F_ah": "physical.e_a",
               "Omega_h": "physical.speed_rpm", "noise_intensity": level}
    for key, value in dim.model_values().items():
        if key != "excitation":
            _merge(model, "model", key, value, sources[key])
    out = dict(data)
    if dim.stiffness_variation is not None:
        model["stiffness"] = _fill_stiffness(model.get("stiffness", {}), dim.stiffness_variation)
    if dim.noise is not None:
        if model.get("case", "A") != "A":
            raise ValueError(f"physical.noise_kind = {phys.noise_kind!r} with model.case = "
                             f"{model['case']!r}: a torque noise enters case A only; for "
                             "cases B-D give model.noise_intensity and [noise] instead")
        noise = _explicit(data.get("noise", {}))
        if noise.get("preset") is not None:
            raise ValueError(f"noise.preset = {noise['preset']!r} conflicts with "
                             f"physical.noise_kind = {phys.noise_kind!r}; give only one")
        width = "physical.noise_bandwidth"
        src = {"kind": "physical.noise_kind", "beta": width, "gamma": width,
               "alpha": width if phys.noise_kind == "first_order" else "physical.noise_centre"}
        for key, value in dim.noise_values().items():
            _merge(noise, "noise", key, value, src[key])
        out["noise"] = noise
    out["model"] = model
    return out


def _fill_stiffness(raw, eps: float) -> dict:
    """``[model.stiffness]`` for ``physical.stiffness_variation = eps``: mean 1 (k_hm is the
    mean), square ``1 -/+ eps`` on equal halves, or harmonic ``1 + eps cos``."""
    st = _explicit(raw)
    kind = st.get("kind", "square")
    src = f"physical.stiffness_variation = {eps!r}"
    if kind == "square":
        for key, value in (("low", 1.0 - eps), ("high", 1.0 + eps), ("duty", 0.5)):
            _merge(st, "model.stiffness", key, value, src)
    elif kind == "harmonic":
        for key, value in (("mean", 1.0), ("eps", eps)):
            _merge(st, "model.stiffness", key, value, src)
    else:
        raise ValueError(f"model.stiffness.kind = {kind!r} with {src}: allowed kinds: "
                         "'square', 'harmonic' (or drop stiffness_variation)")
    return st


def _run_sections(data: dict):
    """``(model, noise, time)`` sections of the raw config ``data``, validated; None where one
    is invalid (the field validation then reports it with its key)."""
    try:
        return (ModelConfig.model_validate(_explicit(data.get("model", {}))),
                NoiseConfig.model_validate(_explicit(data.get("noise", {}))),
                TimeConfig.model_validate(_explicit(data.get("time", {}))))
    except ValidationError:
        return None


def _numeric_end_sections(data: dict):
    """:func:`_run_sections` of a run with a numeric ``[time] end``; None for an invalid
    section (the field validation then reports it with its key) or a stationary end."""
    sections = _run_sections(data)
    if sections is None or sections[2].stationary:
        return None
    return sections


def _phase_case_defaults(data: dict) -> dict:
    """Cases C and D with a filter and a numeric ``[time] end``: ``[pi] adapt_box`` and
    ``box_tail`` (and in case C ``chain`` and ``dt``), where not given, get the rules measured
    for them (a new dict; invalid sections are left to the field validation): case C's
    ``chain = "matched"`` (:data:`~gearpi.defaults.CASE_C_CHAIN`); with it, where ``dt`` is
    not given and the stepping is not adaptive, the graded step (``graded = true``,
    :data:`~gearpi.defaults.CASE_C_GRADED`, ``dt = t_p / 100`` the longest); otherwise ``dt =
    t_p / n`` with ``n`` from :func:`~gearpi.defaults.case_c_steps_per_period` at the end under
    the chain's phase bound (:func:`~gearpi.defaults.case_c_phase_max`); and
    :data:`~gearpi.defaults.PHASE_CASE_PI_DEFAULTS` (the measurements: docs/methods.md,
    "Cases C and D: defaults of their own").
    """
    pi = _explicit(data.get("pi", {}))
    if all(k in pi for k in ("dt", "chain", "graded", *PHASE_CASE_PI_DEFAULTS)):
        return data
    sections = _run_sections(data)
    if sections is None:
        return data  # reported with its key by the field validation
    model, noise, time = sections
    flt = noise.build()
    if model.case not in ("C", "D") or flt.n_states == 0 or time.stationary:
        return data
    if model.case == "C":
        gear = model.build()
        t_p = gear.t_p
        scale = t_p if time.unit == "periods" else 1.0
        save = time.save if time.save is not None else [time.end]
        t_end = max([time.end, *save]) * scale
        pi.setdefault("chain", CASE_C_CHAIN)
        if ("dt" not in pi and pi.get("stepping", "fixed") != "adaptive"
                and pi["chain"] == "matched"):  # measured with the matched chain
            pi.setdefault("graded", CASE_C_GRADED)
        if pi.get("graded", False):  # dt is the longest step, the phase rule shortens it
            n = CASE_C_STEP_DIVISOR
        else:
            n = case_c_steps_per_period(flt, gear.params().lam, t_p, t_end,
                                        case_c_phase_max(pi["chain"]))
        pi.setdefault("dt", t_p / n / scale)
    for key, value in PHASE_CASE_PI_DEFAULTS.items():
        pi.setdefault(key, value)
    return {**data, "pi": pi}


def _active_set_default(data: dict) -> dict:
    """A numeric ``[time] end`` without ``[pi] active_threshold``: the active set's threshold
    where it was measured faster than the dense engine at the same answer
    (:func:`~gearpi.defaults.active_threshold_default`: a first-order filter in case D, a
    second-order one in cases A and B); a new dict (invalid sections are left to the field
    validation)."""
    pi = _explicit(data.get("pi", {}))
    if "active_threshold" in pi:
        return data
    sections = _numeric_end_sections(data)
    if sections is None:
        return data
    model, noise, _ = sections
    try:
        threshold = active_threshold_default(model.case, noise.build())
    except ValueError:
        return data  # reported with its key by the field validation
    if threshold is None:
        return data
    return {**data, "pi": {**pi, "active_threshold": threshold}}


def _forcing_chain_default(data: dict) -> dict:
    """Cases A, B and D with a first-order filter, fixed or adaptive stepping: ``[pi] chain``,
    where not given, is :data:`~gearpi.defaults.FORCING_CHAIN` (the matched chain,
    :func:`gearpi.model.sde.forcing_match_factor`, :func:`gearpi.model.sde.
    phase_match_factors`); a new dict (invalid sections are left to the field validation)."""
    pi = _explicit(data.get("pi", {}))
    if "chain" in pi or pi.get("stepping", "fixed") == "event":
        return data
    sections = _run_sections(data)
    if sections is None:
        return data  # reported with its key by the field validation
    model, noise, _ = sections
    if model.case not in ("A", "B", "D"):
        return data
    try:
        flt = noise.build()
    except ValueError:
        return data  # reported with its key by the field validation
    if flt.kind != "first_order":
        return data
    pi["chain"] = FORCING_CHAIN
    return {**data, "pi": pi}


def _long_step_default(data: dict) -> dict:
    """A fixed-step run without ``[pi] dt`` and ``[first_passage]``, with a numeric end,
    gets :func:`~gearpi.defaults.long_step`'s step where that rule applies (cases A and B with
    backlash and a first-order filter, slow or with the matched chain; case A with a
    second-order one, case B with a slow second-order one; case D with a slow first-order
    one, with :func:`~gearpi.defaults.long_step_substeps` RK4 sub-steps where ``[pi]
    substeps`` is not given either: ``t_p / 50``); a new dict (invalid sections are left to
    the field validation)."""
    pi = _explicit(data.get("pi", {}))
    if ("dt" in pi or pi.get("stepping", "fixed") != "fixed"
            or data.get("first_passage") is not None):
        return data
    sections = _numeric_end_sections(data)
    if sections is None:
        return data
    model, noise, time = sections
    try:
        gear, flt = model.build(), noise.build()
    except ValueError:
        return data  # reported with its key by the field validation
    substeps = long_step_substeps(model.case)
    if substeps > 1 and "substeps" in pi:
        return data  # the step was measured with its sub-steps only
    dt = long_step(model.case, model.backlash.enabled, flt, gear.t_p,
                   pi.get("chain", "frozen"))
    if dt is None:
        return data
    pi["dt"] = dt / (gear.t_p if time.unit == "periods" else 1.0)
    if substeps > 1:
        pi["substeps"] = substeps
    return {**data, "pi": pi}


class Config(_Section):
    """The whole run configuration (every section optional; defaults are the paper's case A
    with preset-free first-order noise ``alpha = 1``)."""

    model: ModelConfig = ModelConfig()
    noise: NoiseConfig = NoiseConfig()
    initial: InitialConfig = InitialConfig()
    time: TimeConfig = TimeConfig()
    grid: GridConfig = GridConfig()
    pi: PIConfig = PIConfig()
    mcs: MCSConfig = MCSConfig()
    physical: PhysicalConfig | None = None
    first_passage: FirstPassageConfig | None = None

    @model_validator(mode="before")
    @classmethod
    def _derived_defaults(cls, data):
        """``[physical]`` given: its derived values fill ``[model]`` and ``[noise]``; then
        the PI defaults of cases C and D (:func:`_phase_case_defaults`), the matched chain of
        a first-order filter in cases A, B and D (:func:`_forcing_chain_default`) and the longer
        fixed step where it was measured (:func:`_long_step_default`), and the active set
        where it was measured faster (:func:`_active_set_default`)."""
        if not isinstance(data, dict):
            return data
        raw = data.get("physical")
        if raw is not None:
            try:
                phys = (raw if isinstance(raw, PhysicalConfig)
                        else PhysicalConfig.model_validate(raw))
            except ValidationError:
                return data  # reported with its key by the field validation
            data = _fill_from_physical(data, phys)
        return _active_set_default(_long_step_default(_forcing_chain_default(
            _phase_case_defaults(data))))

    @model_validator(mode="after")
    def _compatible(self):
        if self.noise_filter().kind == "white" and self.model.case in ("C", "D"):
            raise ValueError(
                f"model.case = {self.model.case!r} with noise.kind = 'white': white noise "
                "inside the cosine of cases C and D is undefined; use case A or B, or a filter"
            )
        self._resolvable_times()
        self._chain_options()
        if self.physical is not None:  # valid SI input that looks like a unit mistake
            import warnings

            from .errors import PlausibilityWarning

            for message in self.physical.build().plausibility():
                warnings.warn(message, PlausibilityWarning, stacklevel=2)
        return self

    def _chain_options(self):
        """``[pi] chain`` and ``substeps`` (issue 17): only where they are defined."""
        chain = self.pi.chain
        case = self.model.case
        if chain == "bridge" and case != "C":
            raise ValueError(f"pi.chain = 'bridge' follows case C's load phase; case {case!r} "
                             "has pi.chain = 'frozen' or 'matched'")
        if chain == "matched" and case in "ABD" and self.noise_filter().kind != "first_order":
            raise ValueError(f"pi.chain = 'matched' in case {case!r} needs a first-order filter "
                             "(it matches the held forcing's low-frequency spectrum, which a "
                             "band-pass second-order filter does not have); use pi.chain = "
                             "'frozen'")
        if chain == "bridge" and self.noise_filter().kind != "first_order":
            raise ValueError("pi.chain = 'bridge' needs a first-order filter (its conditional "
                             "law given the slice is derived for that only); use "
                             "pi.chain = 'matched'")
        if self.pi.graded and (case != "C" or self.noise_filter().n_states == 0
                               or self.pi.stepping == "adaptive"):
            raise ValueError("pi.graded = true follows case C's load phase with a filter, in "
                             f"fixed or event stepping (here case {case!r}, stepping "
                             f"{self.pi.stepping!r}); set pi.graded = false")
        if (self.pi.substeps > 1 or chain != "frozen") and self.pi.stepping == "event":
            raise ValueError("pi.substeps > 1 or pi.chain != 'frozen' with pi.stepping = "
                             "'event': the event pullback splits one frozen RK4 step at the "
                             "kink and has neither; use stepping = 'fixed' or 'adaptive'")

    def _resolvable_times(self):
        """Save times (and 0) closer than the schedule's resolution would be merged into one
        instant (:mod:`gearpi.schedule`); refuse them rather than skip a save time."""
        if self.time.stationary:  # period samples and phases: well apart by construction
            return
        scale = self.time_scale
        tol = MERGE_RTOL * max(self.time.end * scale, 1.0)
        save = self.time.save if self.time.save is not None else [self.time.end]
        instants = [0.0, *[s for s in save if s > 0.0]]
        for a, b in pairwise(instants):
            if (b - a) * scale <= tol:
                raise ValueError(
                    f"time.save = {save}: the instants {a} and {b} are closer than the time "
                    f"resolution ({tol / scale:.3g} {self.time.unit}); merge them"
                )

    # -- derived objects ------------------------------------------------------------------
    def gear(self) -> GearModel:
        """The dimensionless gear model of ``[model]``.

        Returns
        -------
        gearpi.model.GearModel
            The model.
        """
        return self.model.build()

    def noise_filter(self) -> NoiseFilter:
        """The noise model of ``[noise]``.

        Returns
        -------
        gearpi.model.NoiseFilter
            The filter, or white noise.
        """
        return self.noise.build()

    @property
    def time_scale(self) -> float:
        """Model time per config time unit: ``t_p`` for ``"periods"``, else 1."""
        return self.gear().t_p if self.time.unit == "periods" else 1.0

    def save_times(self) -> list[float]:
        """Save times in model time (``[time] save``, or just ``end``). With ``end =
        "stationary"``: every instant the run may save, ``j t_p / save_phases`` for ``j = 0 ..
        max_periods * save_phases`` (the period samples and the phases between them; the
        engines keep only the final period, :mod:`gearpi.stationary`).

        Returns
        -------
        list of float
            The save times, dimensionless (units of ``1/omega_n``), in the order given.
        """
        if self.time.stationary:
            k = self.time.save_phases
            t_p = self.gear().t_p
            return [j * t_p / k for j in range(self.time.max_periods * k + 1)]
        save = self.time.save if self.time.save is not None else [self.time.end]
        return [s * self.time_scale for s in save]

    def to_toml(self) -> str:
        """The full configuration, defaults included, as TOML (stored in every result).

        Returns
        -------
        str
            The TOML text (keys whose value is None left out).
        """
        return dumps_toml(self.model_dump(mode="json", exclude_none=True))


# -- loading ----------------------------------------------------------------------------
_BOUND_OPS = {
    "greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
    "less_than": ("<", "lt"), "less_than_equal": ("<=", "le"),
}


def _format_error(err: ValidationError, cls: type[BaseModel]) -> str:
    e = err.errors()[0]
    loc = [str(x) for x in e["loc"] if not isinstance(x, int)]
    key = ".".join(loc) + "".join(f"[{x}]" for x in e["loc"] if isinstance(x, int))
    value = e.get("input")
    msg = e["msg"].removeprefix("Value error, ")
    op = _BOUND_OPS.get(e["type"])
    if op is not None:
        msg = f"allowed: {op[0]} {e['ctx'][op[1]]}"
    if not loc:
        return f"config error: {msg}"
    if e["type"] == "extra_forbidden":
        section = _section_class(cls, loc[:-1])
        allowed = ", ".join(section.model_fields) if section is not None else "?"
        return f"config error: {key} = {value!r}: unknown key; allowed keys here: {allowed}"
    if e["type"] == "missing":
        return f"config error: {key} is required"
    if isinstance(value, dict):
        return f"config error: {key}: {msg}"
    return f"config error: {key} = {value!r}: {msg}"


def _section_class(cls, loc):
    for name in loc:
        field = cls.model_fields.get(name)
        if field is None:
            return None
        ann = field.annotation
        args = getattr(ann, "__args__", None)
        cls = next((a for a in (args or (ann,)) if isinstance(a, type) and
                    issubclass(a, BaseModel)), None)
        if cls is None:
            return None
    return cls


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"section.key=value"`` -> (["section", "key"], value); the value is read as TOML
    (``1.5``, ``true``, ``"A"``, ``[0, 1]``), or as a bare string when it is not valid TOML.

    Parameters
    ----------
    item : str
        One ``--set`` item, ``"section.key=value"``.

    Returns
    -------
    path : list of str
        The dotted key, split.
    value : object
        The value.

    Raises
    ------
    gearpi.errors.ConfigError
        No ``=``, or an empty key part.
    """
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    key, raw = item.split("=", 1)
    path = [k.strip() for k in key.strip().split(".")]
    if not all(path):
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return path, value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Set each ``section.key=value`` of ``overrides`` in the nested dict ``data``.

    Parameters
    ----------
    data : dict
        The parsed TOML; changed in place.
    overrides : list of str
        ``"section.key=value"`` items (:func:`parse_override`), applied in order.

    Returns
    -------
    dict
        ``data``.

    Raises
    ------
    gearpi.errors.ConfigError
        A malformed item, or a key under a value that is not a section.
    """
    for item in overrides:
        path, value = parse_override(item)
        node = data
        for k in path[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: {k} is not a section")
        node[path[-1]] = value
    return data


def config_from_dict(data: dict) -> Config:
    """Validate a configuration given as nested dicts (the parsed TOML of
    :func:`load_config`); numbers may be numpy scalars, booleans only where a key is one.
    Raises :class:`ConfigError` (one line).

    Parameters
    ----------
    data : dict
        The configuration as nested dicts, section by section.

    Returns
    -------
    Config
        The validated configuration, defaults filled in.

    Raises
    ------
    gearpi.errors.ConfigError
        An unknown key, a wrong type or a value out of range, in one line naming the key.
    """
    try:
        cfg = Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_error(err, Config)) from None
    return cfg


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Read, override and validate a TOML configuration.

    Parameters
    ----------
    path : str or Path or None
        The TOML file; ``None``: the defaults only.
    overrides : sequence of str
        ``"section.key=value"`` items, the value read as TOML (``"model.case='C'"``,
        ``"time.save=[1, 5, 10]"``), applied in order (what ``--set`` does).

    Returns
    -------
    Config
        The validated configuration, defaults filled in (and ``[model]``/``[noise]`` derived
        from ``[physical]`` when given).

    Raises
    ------
    ConfigError
        A missing or malformed file, an unknown key, a wrong type or a value out of range:
        the message is one line naming the key, the value and what is allowed.

    Warns
    -----
    gearpi.model.physical.PlausibilityWarning
        ``[physical]`` values that look like a unit mistake (a base diameter in mm, ...).
    """
    data: dict = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config error: file {str(p)!r} not found")
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"config error: {p}: malformed TOML: {err}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"config error: {p}: not a UTF-8 text file") from None
    return config_from_dict(apply_overrides(data, list(overrides)))


# -- a small TOML writer (tomllib reads only) -------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(data: dict, prefix: str = "") -> str:
    """Nested dict of scalars, lists and tables -> TOML text (tables as ``[a.b]`` headers).

    Parameters
    ----------
    data : dict
        Booleans, numbers, strings, lists and nested dicts.
    prefix : str
        The dotted table name of ``data`` (empty at the top level).

    Returns
    -------
    str
        The TOML text.

    Raises
    ------
    TypeError
        A value of another type.
    """
    flat = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    out = []
    if flat:
        out += ([f"[{prefix}]"] if prefix else []) + flat + [""]
    for k, v in data.items():
        if isinstance(v, dict):
            out.append(dumps_toml(v, f"{prefix}.{k}" if prefix else k))
    return "\n".join(out)
