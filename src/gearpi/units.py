"""Results in physical units (analysis layer; the scales of the paper's Appendix, A11).

A result Dataset (``docs/results.md``) is dimensionless. :func:`to_physical` rescales it with
the ``[physical]`` section of the configuration stored in it (``attrs["config"]``):

=========  ==========================================  ============  =====================
axis       physical quantity                            unit          factor (SI -> shown)
=========  ==========================================  ============  =====================
time       time ``t_bar = t / omega_n``                 ms            ``1e3 / omega_n``
x1         transmission error ``q_bar = b x1``          um            ``1e6 b``
x2         its rate ``dq_bar/dt_bar = b omega_n x2``    mm/s          ``1e3 b omega_n``
x3 (1st)   pinion torque noise ``T_w = sigma_T F_s``    N m           ``sigma_T``
x3 (2nd)   filter state ``G_bar = sigma_T omega_n G``   N m/s         ``sigma_T omega_n``
x4 (2nd)   pinion torque noise ``T_w = sigma_T F_s``    N m           ``sigma_T``
=========  ==========================================  ============  =====================

(filter axes keep unit ``1`` without a filtered torque noise in ``[physical]``). Every
variable named ``pdf_*`` is divided by the product of the factors of its state axes (the
Jacobian of the scaling), so it still integrates to its mass on the new coordinates. The
measures of :func:`gearpi.reliability.add_reliability` keep their meaning: probabilities and
events per period are unchanged, the ``level`` axis and ``x1_mean/std/rms/quantile`` go to um,
the crossing rates from per unit model time to per second (times ``omega_n``; the MCS's
counted ones too, with ``level_counted`` in um and ``crossing_window_start`` in ms); the MCS's
``state_mean``, ``state_mean_stderr`` and ``state_cov`` are scaled per state. The other
PI's adaptive-box variables follow their axis: ``native_x1/x2`` and ``box_x*_min/max``,
``step_box_x*_min/max`` in um and mm/s, the densities ``native_pdf_x1/x2`` over the axis
factor, ``step_t`` and ``step_dt`` in ms, and the attribute ``t_p`` (the mesh period) in ms
like ``time`` (its unit in ``t_p_units``; :func:`mesh_period`). The other variables
(``mass``, probabilities, losses, ...) are left as they are and marked ``units = "1"`` with a
``units_note`` saying so. CF ``units`` attributes are set; :func:`axis_label` gives plot
labels and :func:`pretty_unit` the printed form of a CF unit (``um-1`` -> ``µm⁻¹``).
Compute reliability measures on the dimensionless result (the backlash boundaries
``x1 = +-1`` are ``q_bar = +-b``), then convert.
"""

from __future__ import annotations

import math
import re
import tomllib

import numpy as np
import xarray as xr

from .config import Config, config_from_dict
from .errors import ConfigError, UnitsError
from .model.physical import derived_attrs

STATE_AXES = ("x1", "x2", "x3", "x4")
#: unit strings (CF / UDUNITS) and their inverses, and the pretty form for plot labels
_UNITS = {
    "ms": ("ms-1", "ms"), "um": ("um-1", "µm"), "mm s-1": ("s mm-1", "mm/s"),
    "N m": ("N-1 m-1", "N m"), "N m s-1": ("N-1 m-1 s", "N m/s"), "1": ("1", ""),
}


def result_config(ds: xr.Dataset) -> Config:
    """The configuration stored in a result (``attrs["config"]``, TOML)."""
    try:
        return config_from_dict(tomllib.loads(ds.attrs["config"]))
    except (KeyError, tomllib.TOMLDecodeError, ConfigError) as err:
        raise UnitsError(f"units error: the result holds no readable config ({err})") from None


def axis_scales(cfg: Config) -> dict[str, tuple[float, str, str]]:
    """``name -> (factor, CF unit, long name)`` for ``time`` and the state axes: the shown
    value is ``factor * dimensionless value`` (table in the module docstring)."""
    if cfg.physical is None:
        raise UnitsError("units error: the result's config has no [physical] section; "
                         "physical units need the gear data (see docs/physical.md)")
    s = cfg.physical.build().scales()
    out = {
        "time": (1e3 * s.time, "ms", "time"),
        "x1": (1e6 * s.length, "um", "q, dynamic minus static transmission error"),
        "x2": (1e3 * s.velocity, "mm s-1", "dq/dt, rate of the transmission error"),
    }
    kind = cfg.noise_filter().kind
    torque = s.torque
    if kind == "first_order":
        out["x3"] = ((torque, "N m", "pinion torque noise T_w") if torque is not None
                     else (1.0, "1", "filter state F_s"))
    elif kind == "second_order":
        out["x3"] = ((torque * s.omega_n, "N m s-1", "filter state G") if torque is not None
                     else (1.0, "1", "filter state G"))
        out["x4"] = ((torque, "N m", "pinion torque noise T_w") if torque is not None
                     else (1.0, "1", "filter state F_s"))
    return out


#: variables of :mod:`gearpi.reliability` and the MCS result measured like x1, or rates
X1_VALUED = ("x1_quantile", "x1_mean", "x1_std", "x1_rms")
RATES = ("upcrossing_rate", "downcrossing_rate", "contact_loss_rate",
         "upcrossing_rate_counted", "downcrossing_rate_counted", "contact_loss_rate_counted",
         "upcrossing_rate_counted_stderr", "downcrossing_rate_counted_stderr",
         "contact_loss_rate_counted_stderr")
#: model-time valued variables (the MCS's counting windows)
TIME_VALUED = ("crossing_window_start",)
#: model-time valued variables of PI's step history (rescaled like ``time``)
STEP_TIME_VALUED = ("step_t", "step_dt")
#: PI's adaptive-box variables measured like a state axis, or densities over one
_BOX_VALUED = re.compile(r"^(?:native_|box_|step_box_)(x[1-4])(?:_min|_max)?$")
_BOX_DENSITY = re.compile(r"^native_pdf_(x[1-4])$")
#: note on the variables :func:`to_physical` leaves as they are
UNCHANGED_NOTE = "model units (dimensionless): the same number in both unit systems"
#: coordinates measured like x1 (levels of the PDF-based and of the counted measures)
LEVEL_COORDS = ("level", "level_counted")
STATE_VALUED = ("state_mean", "state_mean_stderr", "state_cov")


def _value_factor(var: xr.DataArray, name: str, f: dict[str, float]):
    """What the values of ``var`` are multiplied by (a number or an array broadcasting over
    ``var``), or ``None`` for a variable left as it is."""
    if name.startswith("pdf_"):  # a density: over the Jacobian of its state axes
        return 1.0 / math.prod(f.get(d, 1.0) for d in var.dims if d in STATE_AXES)
    if name in X1_VALUED:
        return f["x1"]
    if name in RATES:  # per unit model time -> per second
        return 1e3 / f["time"]
    if name in TIME_VALUED or name in STEP_TIME_VALUED:
        return f["time"]
    if m := _BOX_VALUED.match(name):
        return f.get(m[1], 1.0)
    if m := _BOX_DENSITY.match(name):
        return 1.0 / f.get(m[1], 1.0)
    if name in STATE_VALUED:  # per element of the state/state2 axes
        fac = np.ones([1] * var.ndim)
        for k, d in enumerate(var.dims):
            if d in ("state", "state2"):
                shape = [1] * var.ndim
                shape[k] = var.shape[k]
                per = [f.get(str(s), 1.0) for s in var[d].values]
                fac = fac * np.reshape(per, shape)
        return fac
    return None


def _rescale(ds: xr.Dataset, f: dict[str, float], inverse: bool = False) -> xr.Dataset:
    """Coordinates (and the x1 ``level``) times their factor, the variables of
    :func:`_value_factor` times theirs; ``inverse``: divided instead."""
    coord = {n: v for n, v in f.items() if n in ds.coords}
    for level in LEVEL_COORDS:
        if level in ds.coords:
            coord[level] = f["x1"]
    out = ds.assign_coords({n: ds[n].values * (1 / v if inverse else v)
                            for n, v in coord.items()})
    for name in ds.data_vars:
        fac = _value_factor(ds[name], str(name), f)
        if fac is not None:
            fac = 1.0 / fac if inverse else fac
            # by values: the old coordinates would not align with the new ones
            out[name] = (ds[name].dims, ds[name].values * fac, dict(ds[name].attrs))
    return out


def _set_units(out: xr.Dataset, scales: dict) -> None:
    """CF ``units`` of the rescaled variables (in place)."""
    for name in out.data_vars:
        name = str(name)
        if name.startswith("pdf_"):
            inv = [_UNITS[scales[d][1]][0] for d in out[name].dims
                   if d in scales and d != "time"]
            out[name].attrs["units"] = " ".join(u for u in inv if u != "1") or "1"
        elif name in X1_VALUED:
            out[name].attrs["units"] = "um"
        elif name in RATES:
            out[name].attrs.update(units="s-1", description="crossings per second")
        elif name in STATE_VALUED:
            out[name].attrs["description"] = "each state in the units of its coordinate"
            if "state" in out[name].coords:
                out[name].attrs["units_per_state"] = ", ".join(
                    f"{st}: {scales[str(st)][1]}" for st in out[name]["state"].values
                    if str(st) in scales)
        elif name in TIME_VALUED or name in STEP_TIME_VALUED:
            out[name].attrs["units"] = "ms"
        elif m := _BOX_VALUED.match(name):
            out[name].attrs["units"] = scales[m[1]][1] if m[1] in scales else "1"
        elif m := _BOX_DENSITY.match(name):
            out[name].attrs["units"] = _UNITS[scales[m[1]][1]][0] if m[1] in scales else "1"
    for level in LEVEL_COORDS:
        if level in out.coords:
            out[level].attrs.update(units="um", long_name="level of q")
    for name in [*out.coords, *out.data_vars]:  # what is left as it is, marked so
        var = out[name]
        if var.dtype.kind in "fiu" and "units" not in var.attrs and name not in STATE_VALUED:
            var.attrs.update(units="1", units_note=UNCHANGED_NOTE)


def to_physical(ds: xr.Dataset) -> xr.Dataset:
    """A result in physical units (the table of the module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        A result in model units whose ``attrs["config"]`` has a ``[physical]`` section
        (a result already in physical units is returned as it is).

    Returns
    -------
    xarray.Dataset
        Coordinates in ms, µm, mm/s and N m, densities divided by the Jacobian (each still
        integrates to its mass), every variable converted or marked ``units = "1"`` with a
        ``units_note``; the attributes ``units_system = "physical"``,
        ``units_factor_<axis>`` (shown = factor x model value), ``t_p`` in ms
        (``t_p_units``) and the derived SI values ``physical_*``.

    Raises
    ------
    UnitsError
        No readable config, or no ``[physical]`` section in it.
    """
    if ds.attrs.get("units_system") == "physical":
        return ds
    cfg = result_config(ds)
    scales = axis_scales(cfg)
    out = _rescale(ds, {n: v[0] for n, v in scales.items()})
    for n, (factor, unit, long_name) in scales.items():
        if n in out.coords:
            out[n].attrs.update(units=unit, long_name=long_name)
        out.attrs[f"units_factor_{n}"] = factor
    _set_units(out, scales)
    out.attrs.update({k: v for k, v in derived_attrs(cfg.physical.build()).items()
                      if k not in out.attrs}, units_system="physical")
    if "t_p" in out.attrs:  # the mesh period in the units of time
        out.attrs.update(t_p=mesh_period(ds) * scales["time"][0], t_p_units="ms")
    return out


def to_dimensionless(ds: xr.Dataset) -> xr.Dataset:
    """The inverse of :func:`to_physical`.

    Parameters
    ----------
    ds : xarray.Dataset
        A result in physical units (one in model units is returned as it is).

    Returns
    -------
    xarray.Dataset
        The result in model units, by the stored ``units_factor_*`` (the ``physical_*``
        attributes stay); ``t_p`` in model time again.
    """
    if ds.attrs.get("units_system") != "physical":
        return ds
    f = {k.removeprefix("units_factor_"): v for k, v in ds.attrs.items()
         if k.startswith("units_factor_")}
    t_p = mesh_period(ds)
    out = _rescale(ds, f, inverse=True)
    for n in [*f, *LEVEL_COORDS]:
        if n in out.coords:
            out[n].attrs["units"] = "1"
    for name in [*out.coords, *out.data_vars]:
        var, name = out[name], str(name)
        if name.startswith("pdf_") or _value_factor(var, name, f) is not None:
            var.attrs["units"] = "1"
        if name in RATES:
            var.attrs["description"] = "crossings per unit model time"
        if var.attrs.get("units_note") == UNCHANGED_NOTE:
            del var.attrs["units_note"]
        var.attrs.pop("units_per_state", None)
    for k in [k for k in out.attrs if k.startswith("units_")]:
        del out.attrs[k]
    if "t_p" in out.attrs:
        out.attrs.update(t_p=t_p / f["time"], t_p_units="1")
    return out


def mesh_period(ds: xr.Dataset) -> float:
    """The mesh period ``t_p = 2 pi / Omega_h`` in the units of ``ds.time``.

    Parameters
    ----------
    ds : xarray.Dataset
        A result (model or physical units).

    Returns
    -------
    float
        ``t_p`` in model time, or in ms for a result in physical units, so that
        ``ds.time / mesh_period(ds)`` counts mesh periods in both. A physical-unit file
        written before ``t_p_units`` existed held ``t_p`` in model time: it is rescaled by
        ``units_factor_time``.
    """
    t_p = float(ds.attrs["t_p"])
    if ds.attrs.get("units_system") == "physical" and "t_p_units" not in ds.attrs:
        t_p *= float(ds.attrs.get("units_factor_time", 1.0))
    return t_p


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def pretty_unit(unit: str) -> str:
    """The printed form of a CF / UDUNITS unit string, for plot labels and tables.

    Parameters
    ----------
    unit : str
        Space-separated factors with integer exponents, e.g. ``"um-1 s mm-1"``.

    Returns
    -------
    str
        ``"µm⁻¹ s mm⁻¹"``: ``um`` as ``µm``, exponents as superscripts; ``""`` for the
        dimensionless ``"1"``. Known compound units keep their usual form (``"mm s-1"`` ->
        ``"mm/s"``).
    """
    if unit in _UNITS:
        return _UNITS[unit][1]
    out = []
    for factor in unit.split():
        m = re.fullmatch(r"([A-Za-z]+)(-?\d+)?", factor)
        if m is None:
            out.append(factor)
            continue
        base = "µm" if m[1] == "um" else m[1]
        out.append(base + (m[2].translate(_SUPERSCRIPT) if m[2] and m[2] != "1" else ""))
    return " ".join(out)


def axis_label(ds: xr.Dataset, name: str) -> str:
    """A plot label for a coordinate of a result.

    Parameters
    ----------
    ds : xarray.Dataset
        A result in model or physical units.
    name : str
        ``"time"``, ``"x1"`` ... ``"x4"``.

    Returns
    -------
    str
        ``"long name [unit]"`` with the unit printed by :func:`pretty_unit` (``µm``,
        ``mm/s``, ``ms``, ``N m``) in physical units; the model's symbol (``"x1 = q"``) for a
        dimensionless result.
    """
    attrs = ds[name].attrs
    pretty = pretty_unit(attrs.get("units", "1"))
    if ds.attrs.get("units_system") != "physical":
        return {"time": "t", "x1": "x1 = q", "x2": "x2 = dq/dt"}.get(name, name)
    return f"{attrs.get('long_name', name)} [{pretty}]" if pretty else attrs.get("long_name", name)


def frequency_hz(omega, cfg: Config) -> np.ndarray:
    """Dimensionless angular frequency -> Hz: ``f = omega omega_n / (2 pi)``."""
    if cfg.physical is None:
        raise UnitsError("units error: the config has no [physical] section")
    return np.asarray(omega, dtype=float) * cfg.physical.build().scales().frequency
