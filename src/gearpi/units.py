"""Results in physical units (analysis layer; the scales of the paper's Appendix, A11).

A result Dataset (DESIGN.md section 4) is dimensionless. :func:`to_physical` rescales it with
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
variables (``mass``, ...) are left as they are. CF ``units`` attributes are set;
:func:`axis_label` gives plot labels. Compute reliability measures on the dimensionless
result (the backlash boundaries ``x1 = +-1`` are ``q_bar = +-b``), then convert.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import xarray as xr

from .config import Config, ConfigError, config_from_dict
from .model.physical import derived_attrs

STATE_AXES = ("x1", "x2", "x3", "x4")
#: unit strings (CF / UDUNITS) and their inverses, and the pretty form for plot labels
_UNITS = {
    "ms": ("ms-1", "ms"), "um": ("um-1", "µm"), "mm s-1": ("s mm-1", "mm/s"),
    "N m": ("N-1 m-1", "N m"), "N m s-1": ("N-1 m-1 s", "N m/s"), "1": ("1", ""),
}


class UnitsError(ValueError):
    """A result that cannot be shown in physical units; the message is one line."""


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
    if name in TIME_VALUED:
        return f["time"]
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
        elif name in TIME_VALUED:
            out[name].attrs["units"] = "ms"
    for level in LEVEL_COORDS:
        if level in out.coords:
            out[level].attrs.update(units="um", long_name="level of q")


def to_physical(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` in physical units (module docstring). Adds the attributes ``units_system =
    "physical"``, ``units_factor_<axis>`` and the derived ``physical_*`` values (SI)."""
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
    return out


def to_dimensionless(ds: xr.Dataset) -> xr.Dataset:
    """The inverse of :func:`to_physical` (by the stored ``units_factor_*``; the
    ``physical_*`` attributes stay)."""
    if ds.attrs.get("units_system") != "physical":
        return ds
    f = {k.removeprefix("units_factor_"): v for k, v in ds.attrs.items()
         if k.startswith("units_factor_")}
    out = _rescale(ds, f, inverse=True)
    for n in [*f, *LEVEL_COORDS]:
        if n in out.coords:
            out[n].attrs["units"] = "1"
    for name in out.data_vars:
        if str(name).startswith("pdf_") or str(name) in (*X1_VALUED, *RATES, *TIME_VALUED):
            out[name].attrs["units"] = "1"
        if str(name) in RATES:
            out[name].attrs["description"] = "crossings per unit model time"
    for k in [k for k in out.attrs if k.startswith("units_")]:
        del out.attrs[k]
    return out


def axis_label(ds: xr.Dataset, name: str) -> str:
    """A plot label for coordinate ``name`` of ``ds``: ``"long name [unit]"`` (``µm``, ``mm/s``,
    ``ms``, ``N m``), or the bare name for a dimensionless result."""
    attrs = ds[name].attrs
    unit = attrs.get("units", "1")
    pretty = _UNITS.get(unit, (None, unit))[1]
    if ds.attrs.get("units_system") != "physical":
        return {"time": "t", "x1": "x1 = q", "x2": "x2 = dq/dt"}.get(name, name)
    return f"{attrs.get('long_name', name)} [{pretty}]" if pretty else attrs.get("long_name", name)


def frequency_hz(omega, cfg: Config) -> np.ndarray:
    """Dimensionless angular frequency -> Hz: ``f = omega omega_n / (2 pi)``."""
    if cfg.physical is None:
        raise UnitsError("units error: the config has no [physical] section")
    return np.asarray(omega, dtype=float) * cfg.physical.build().scales().frequency
