"""Physical gear data -> the dimensionless model, and the scales back (paper Appendix, A1-A12).

Pure conversion, SI units throughout (kg m^2, m, N/m, N s/m, N m, rad/s, Hz, rpm only for the
rotational speed). Nothing here knows of solvers or files.

The two-degree-of-freedom pair (A1, A2) reduces to one equation in the relative coordinate
``q = d_g1 theta_1 / 2 - d_g2 theta_2 / 2 - e`` (A3, A4):

    m_c1 q'' + c_h q' + k_h(t) f(q) = F_m + F_ah(t) + F_W(t)

with ``m_c1`` (A5a), ``F_m = 2 T_g1m / d_g1`` (A6), ``F_ah = -m_c1 e''`` (A8) and
``F_W = 2 m_c1 T_g1w / m_c2`` (A9, the noise torque on the pinion; the gear's ``T_g2w`` is
not modelled). Scaling (text after A10): ``omega_n = sqrt(k_hm / m_c1)``, ``t = omega_n t_bar``,
``q = q_bar / b``, ``zeta = c_h / (2 m_c1 omega_n)``, ``Omega_h = Omega_bar_h / omega_n``,
forces over ``b k_hm``.

EXCITATION CONVENTION. The static transmission error is ``e(t_bar) = e_a cos(Omega_bar_h
t_bar)``, so (A8) gives the force ``m_c1 e_a Omega_bar_h^2 cos(...)``, i.e. the dimensionless
loading amplitude ``A = (e_a / b) Omega_h^2``. Both conventions of ``docs/model.md`` describe
this same force ``A = F_ah c``; they differ only in what is called ``F_ah``:

- ``"force"`` (``c = 1``, eq. 1; also the Appendix's own definition ``F_ah = F_bar_ah /
  (b k_hm)``): ``F_ah = (e_a / b) Omega_h^2``;
- ``"transmission_error"`` (``c = Omega_h^2``, eqs. 3-6, A11; ``F_ah`` is the dimensionless
  static transmission error ``e = e_bar / b``): ``F_ah = e_a / b``.

NOISE. The pinion's torque noise ``T_w = sigma_T F_s`` with ``F_s`` the unit-variance output of
the dimensionless filter (our presets' "equal energy" normalisation), so
``lambda = kappa sigma_T`` with ``kappa = m_c1 d_g1 / (2 I_g1 b k_hm)`` (A9 over ``b k_hm``).
Spectra (one-sided PSD ``G(f)`` in (N m)^2/Hz, half-power bandwidth ``df`` in Hz):

- first order (eq. 7): corner ``f_c``: ``alpha = 2 pi f_c / omega_n``; ``sigma_T^2 = G(0) pi
  f_c / 2``;
- second order (eq. 10; its PSD eq. 12 peaks at ``sqrt(alpha)`` with half-power bandwidth
  exactly ``beta``): ``alpha = (2 pi f_0 / omega_n)^2``, ``beta = 2 pi df / omega_n``;
  ``sigma_T^2 = G(f_0) pi df / 2``;
- white: level ``G`` (flat); ``T_w = sqrt(G / 2) N(t_bar)``, and since
  ``N(t_bar) = sqrt(omega_n) N(t)``, ``lambda = kappa sqrt(G omega_n / 2)``.

Only loading case A (noise in the mean torque, eq. 3) has a torque noise; cases B-D take their
``lambda`` in dimensionless form.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from ..errors import PlausibilityWarning as PlausibilityWarning  # importable here as before
from .gear import EXCITATIONS
from .noise import NoiseFilter

#: kinds of torque noise spectrum (the dimensionless filter kinds of :mod:`gearpi.model.noise`)
TORQUE_NOISE_KINDS = ("white", "first_order", "second_order")


def _is_number(value) -> bool:
    """A real number, Python's or numpy's (``np.float32``, ``np.int64``), not a boolean."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
            and math.isfinite(value))


def _check(name: str, value, *, positive: bool = True) -> None:
    ok = _is_number(value)
    if not ok or (positive and value <= 0) or (not positive and value < 0):
        allowed = "a finite number > 0" if positive else "a finite number >= 0"
        raise ValueError(f"{name} = {value!r}: must be {allowed}")


#: the SI unit of every input (the keys of ``[physical]``)
INPUT_UNITS = {
    "I_g1": "kg m^2", "I_g2": "kg m^2", "d_g1": "m", "d_g2": "m", "k_hm": "N/m", "b": "m",
    "T_g1m": "N m", "e_a": "m", "speed_rpm": "rev/min", "z_g1": "teeth", "c_h": "N s/m",
    "damping_ratio": "1", "stiffness_variation": "1", "noise_kind": "-",
    "noise_torque_rms": "N m", "noise_torque_psd": "(N m)^2/Hz", "noise_bandwidth": "Hz",
    "noise_centre": "Hz",
}

#: bounds outside which :meth:`GearPhysical.plausibility` warns (SI)
PLAUSIBLE = {"diameter_m": 10.0, "length_m": 1e-2, "stiffness_N_m": 1e6,
             "inertia_kg_m2": 1e4, "Omega_h": (1e-2, 1e2)}


@dataclass(frozen=True)
class TorqueNoise:
    """Torque noise on the pinion, ``T_g1w`` of (A9). Build with :meth:`white`,
    :meth:`first_order` or :meth:`second_order`.

    ``rms`` in N m (filtered kinds), ``psd`` the one-sided PSD level in (N m)^2/Hz (white: the
    flat level; first order: ``G(0)``; second order: the peak ``G(f_0)``), ``bandwidth`` the
    half-power bandwidth in Hz (first order: the corner frequency), ``centre`` the peak
    frequency ``f_0`` in Hz (second order). Exactly one of ``rms``/``psd`` for the filtered
    kinds; white noise has only ``psd``.
    """

    kind: str
    rms: float | None = None
    psd: float | None = None
    bandwidth: float | None = None
    centre: float | None = None

    def __post_init__(self):
        if self.kind not in TORQUE_NOISE_KINDS:
            raise ValueError(f"noise kind = {self.kind!r}: allowed: {TORQUE_NOISE_KINDS}")
        need = {"white": ("psd",), "first_order": ("bandwidth",),
                "second_order": ("bandwidth", "centre")}[self.kind]
        banned = {"white": ("rms", "bandwidth", "centre"), "first_order": ("centre",),
                  "second_order": ()}[self.kind]
        for name in need:
            if getattr(self, name) is None:
                raise ValueError(f"noise {name} is required for kind {self.kind!r}")
        for name in banned:
            if getattr(self, name) is not None:
                raise ValueError(f"noise {name} does not apply to kind {self.kind!r}")
        if self.kind != "white" and (self.rms is None) == (self.psd is None):
            raise ValueError(f"noise kind {self.kind!r}: give exactly one of rms, psd")
        for name in ("rms", "psd", "bandwidth", "centre"):
            if getattr(self, name) is not None:
                _check(f"noise {name}", getattr(self, name))
                object.__setattr__(self, name, float(getattr(self, name)))

    @classmethod
    def white(cls, psd: float) -> TorqueNoise:
        return cls("white", psd=psd)

    @classmethod
    def first_order(cls, bandwidth: float, rms: float | None = None,
                    psd: float | None = None) -> TorqueNoise:
        return cls("first_order", rms=rms, psd=psd, bandwidth=bandwidth)

    @classmethod
    def second_order(cls, centre: float, bandwidth: float, rms: float | None = None,
                     psd: float | None = None) -> TorqueNoise:
        return cls("second_order", rms=rms, psd=psd, bandwidth=bandwidth, centre=centre)

    @property
    def sigma(self) -> float:
        """RMS torque ``sigma_T`` in N m (``inf`` for white noise): given, or from the PSD
        level, ``sigma^2 = G pi df / 2`` (module docstring)."""
        if self.kind == "white":
            return math.inf
        if self.rms is not None:
            return float(self.rms)
        return math.sqrt(self.psd * math.pi * self.bandwidth / 2.0)


@dataclass(frozen=True)
class Scales:
    """The units of the dimensionless model in SI: ``q_bar = length * x1``, ``t_bar = time *
    t``, ``dq_bar/dt_bar = velocity * x2``, ``omega_bar = omega_n * omega``; ``force = b
    k_hm`` is the unit of the loading; ``torque`` (N m) the unit of the filter output F_s
    (``sigma_T``, ``None`` without a filtered torque noise)."""

    length: float  # m, half backlash b
    time: float  # s, 1 / omega_n
    velocity: float  # m/s, b omega_n
    omega_n: float  # rad/s
    force: float  # N, b k_hm
    m_c1: float  # kg, eq. (A5a)
    torque: float | None = None  # N m, sigma_T

    @property
    def frequency(self) -> float:
        """Hz per unit of dimensionless angular frequency: ``omega_n / (2 pi)``."""
        return self.omega_n / (2.0 * math.pi)


@dataclass(frozen=True)
class Dimensionless:
    """The dimensionless numbers derived from :class:`GearPhysical` (A11 with our conventions).

    ``noise_intensity`` (lambda) and ``noise`` (the unit-variance filter, or white) are
    ``None`` without a torque noise; ``stiffness_variation`` is ``None`` when not given.
    """

    zeta: float
    F_m: float
    F_ah: float
    Omega_h: float
    excitation: str
    noise_intensity: float | None = None
    noise: NoiseFilter | None = None
    stiffness_variation: float | None = None

    def model_values(self) -> dict[str, float | str]:
        """The ``[model]`` keys this fixes (``noise_intensity`` only with a noise)."""
        out = {"zeta": self.zeta, "F_m": self.F_m, "F_ah": self.F_ah,
               "Omega_h": self.Omega_h, "excitation": self.excitation}
        if self.noise_intensity is not None:
            out["noise_intensity"] = self.noise_intensity
        return out

    def noise_values(self) -> dict[str, float | str]:
        """The ``[noise]`` keys this fixes (empty without a noise; white: only ``kind``)."""
        if self.noise is None:
            return {}
        if self.noise.kind == "white":
            return {"kind": "white"}
        out = {"kind": self.noise.kind, "alpha": self.noise.alpha, "gamma": self.noise.gamma}
        if self.noise.kind == "second_order":
            out["beta"] = self.noise.beta
        return out


def equivalent_mass(I_g1: float, I_g2: float, d_g1: float, d_g2: float) -> float:
    """``m_c1 = 4 I_g1 I_g2 / (d_g2^2 I_g1 + d_g1^2 I_g2)``, eq. (A5a), in kg
    (inertias in kg m^2, base-circle diameters in m)."""
    return 4.0 * I_g1 * I_g2 / (d_g2**2 * I_g1 + d_g1**2 * I_g2)


def mesh_frequency(speed_rpm: float, z_g1: int) -> float:
    """Mesh angular frequency ``Omega_bar_h = 2 pi z_g1 n_g1 / 60`` in rad/s (pinion speed
    ``n_g1`` in rpm, ``z_g1`` pinion teeth)."""
    return 2.0 * math.pi * z_g1 * speed_rpm / 60.0


@dataclass(frozen=True)
class GearPhysical:
    """A spur gear pair in SI units (paper Appendix, Fig. 1).

    ``I_g1, I_g2``: rotary inertias (kg m^2); ``d_g1, d_g2``: base-circle diameters (m);
    ``k_hm``: mean mesh stiffness (N/m); ``b``: half backlash (m); ``T_g1m``: mean pinion
    torque (N m); ``e_a``: amplitude of the static transmission error ``e_a cos(Omega_bar_h
    t_bar)`` (m); ``speed_rpm``: pinion speed (rev/min); ``z_g1``: pinion teeth; damping: exactly
    one of ``c_h`` (N s/m) and ``damping_ratio`` (zeta itself); ``stiffness_variation``:
    relative amplitude ``eps`` of ``k_h / k_hm`` (dimensionless, optional); ``noise``: the
    pinion's torque noise (optional).
    """

    I_g1: float
    I_g2: float
    d_g1: float
    d_g2: float
    k_hm: float
    b: float
    T_g1m: float
    e_a: float
    speed_rpm: float
    z_g1: int
    c_h: float | None = None
    damping_ratio: float | None = None
    stiffness_variation: float | None = None
    noise: TorqueNoise | None = field(default=None)

    def __post_init__(self):
        for name in ("I_g1", "I_g2", "d_g1", "d_g2", "k_hm", "b", "speed_rpm"):
            _check(name, getattr(self, name))
        _check("e_a", self.e_a, positive=False)
        if not _is_number(self.T_g1m):
            raise ValueError(f"T_g1m = {self.T_g1m!r}: must be a finite number")
        if (not isinstance(self.z_g1, numbers.Integral) or isinstance(self.z_g1, bool)
                or self.z_g1 < 1):
            raise ValueError(f"z_g1 = {self.z_g1!r}: must be an integer >= 1")
        if (self.c_h is None) == (self.damping_ratio is None):
            raise ValueError("give exactly one of c_h (N s/m) and damping_ratio")
        _check("c_h" if self.c_h is not None else "damping_ratio",
               self.c_h if self.c_h is not None else self.damping_ratio, positive=False)
        if self.stiffness_variation is not None:
            eps = self.stiffness_variation
            _check("stiffness_variation", eps, positive=False)
            if eps >= 1:
                raise ValueError(f"stiffness_variation = {eps!r}: must lie in [0, 1)")
        for name in ("I_g1", "I_g2", "d_g1", "d_g2", "k_hm", "b", "T_g1m", "e_a", "speed_rpm",
                     "c_h", "damping_ratio", "stiffness_variation"):  # numpy scalars: floats
            if getattr(self, name) is not None:
                object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "z_g1", int(self.z_g1))

    def plausibility(self) -> list[str]:
        """Messages for valid but implausible SI values, each naming the likely unit mistake
        (empty for a plausible gear pair).

        Returns
        -------
        list of str
            One line per finding: a base diameter above 10 m (given in mm?), a half backlash
            or transmission error above 10 mm (given in um or mm?), a mesh stiffness below
            1e6 N/m (given in N/um or N/mm?), an inertia above 1e4 kg m^2, or a mesh to
            natural frequency ratio ``Omega_h`` outside [1e-2, 1e2].
        """
        out = []
        for name in ("d_g1", "d_g2"):
            d = getattr(self, name)
            if d > PLAUSIBLE["diameter_m"]:
                out.append(f"physical.{name} = {d:g} m: a base-circle diameter above "
                           f"{PLAUSIBLE['diameter_m']:g} m; given in mm? (in m: {d / 1e3:g})")
        for name, what in (("b", "half backlash"), ("e_a", "transmission error amplitude")):
            v = getattr(self, name)
            if v > PLAUSIBLE["length_m"]:
                out.append(f"physical.{name} = {v:g} m: a {what} above "
                           f"{PLAUSIBLE['length_m'] * 1e3:g} mm; given in um or mm? "
                           f"(in m: {v / 1e6:g} or {v / 1e3:g})")
        if self.k_hm < PLAUSIBLE["stiffness_N_m"]:
            out.append(f"physical.k_hm = {self.k_hm:g} N/m: a mesh stiffness below "
                       f"{PLAUSIBLE['stiffness_N_m']:g} N/m; given in N/um or N/mm? "
                       f"(in N/m: {self.k_hm * 1e6:g} or {self.k_hm * 1e3:g})")
        for name in ("I_g1", "I_g2"):
            v = getattr(self, name)
            if v > PLAUSIBLE["inertia_kg_m2"]:
                out.append(f"physical.{name} = {v:g} kg m^2: an inertia above "
                           f"{PLAUSIBLE['inertia_kg_m2']:g} kg m^2; given in kg mm^2?")
        ratio = self.Omega_bar_h / self.omega_n
        lo, hi = PLAUSIBLE["Omega_h"]
        if not lo <= ratio <= hi:
            out.append(f"Omega_h = {ratio:.3g} (mesh / natural frequency) outside [{lo:g}, "
                       f"{hi:g}]: check the units of I_g1, I_g2 (kg m^2), d_g1, d_g2 (m), "
                       "k_hm (N/m) and speed_rpm (rev/min)")
        return out

    # -- eqs. (A5)-(A9) ---------------------------------------------------------------------
    @property
    def m_c1(self) -> float:
        """Equivalent mass, eq. (A5a), kg."""
        return equivalent_mass(self.I_g1, self.I_g2, self.d_g1, self.d_g2)

    @property
    def omega_n(self) -> float:
        """``sqrt(k_hm / m_c1)``, rad/s."""
        return math.sqrt(self.k_hm / self.m_c1)

    @property
    def mesh_force(self) -> float:
        """Mean mesh force ``F_bar_m = 2 T_g1m / d_g1``, eq. (A6), N."""
        return 2.0 * self.T_g1m / self.d_g1

    @property
    def torque_to_force(self) -> float:
        """``2 m_c1 / m_c2 = m_c1 d_g1 / (2 I_g1)`` (1/m): mesh force per pinion torque
        fluctuation, eqs. (A5b, A9)."""
        return self.m_c1 * self.d_g1 / (2.0 * self.I_g1)

    @property
    def Omega_bar_h(self) -> float:
        """Mesh angular frequency, rad/s (:func:`mesh_frequency`)."""
        return mesh_frequency(self.speed_rpm, self.z_g1)

    def scales(self) -> Scales:
        """The SI units of the dimensionless quantities (text after eq. A10)."""
        wn = self.omega_n
        sigma = self.noise.sigma if self.noise is not None else math.inf
        return Scales(length=self.b, time=1.0 / wn, velocity=self.b * wn, omega_n=wn,
                      force=self.b * self.k_hm, m_c1=self.m_c1,
                      torque=sigma if math.isfinite(sigma) else None)

    def dimensionless(self, excitation: str = "force") -> Dimensionless:
        """zeta, F_m, F_ah, Omega_h, lambda and the filter (module docstring, A5-A11)."""
        if excitation not in EXCITATIONS:
            raise ValueError(f"excitation = {excitation!r}: allowed: {EXCITATIONS}")
        wn, force = self.omega_n, self.b * self.k_hm
        zeta = (self.damping_ratio if self.damping_ratio is not None
                else self.c_h / (2.0 * self.m_c1 * wn))
        Omega_h = self.Omega_bar_h / wn
        te = self.e_a / self.b  # dimensionless static transmission error amplitude
        F_ah = te * Omega_h**2 if excitation == "force" else te
        lam, filt = self._noise(wn, force)
        return Dimensionless(zeta=zeta, F_m=self.mesh_force / force, F_ah=F_ah,
                             Omega_h=Omega_h, excitation=excitation, noise_intensity=lam,
                             noise=filt, stiffness_variation=self.stiffness_variation)

    def _noise(self, wn: float, force: float) -> tuple[float | None, NoiseFilter | None]:
        n = self.noise
        if n is None:
            return None, None
        kappa = self.torque_to_force / force  # 1/(N m)
        if n.kind == "white":
            return kappa * math.sqrt(n.psd * wn / 2.0), NoiseFilter.white()
        beta_bar = 2.0 * math.pi * n.bandwidth / wn
        if n.kind == "first_order":
            filt = NoiseFilter.first_order_equal_energy(beta_bar)
        else:
            alpha = (2.0 * math.pi * n.centre / wn) ** 2
            filt = NoiseFilter.second_order_equal_energy(alpha, beta_bar)
        return kappa * n.sigma, filt

    # -- the inverse ------------------------------------------------------------------------
    @classmethod
    def from_dimensionless(
        cls, dim: Dimensionless, *, I_g1: float, I_g2: float, d_g1: float, d_g2: float,
        k_hm: float, b: float, z_g1: int, damping: str = "c_h", noise_level: str = "rms",
    ) -> GearPhysical:
        """The gear pair with the given inertias, diameters, stiffness, backlash and teeth
        whose :meth:`dimensionless` is ``dim`` (inverts A5-A11). ``damping``: store ``"c_h"``
        or ``"damping_ratio"``; ``noise_level``: store ``"rms"`` or ``"psd"`` (filtered
        noise; white noise always has ``psd``). A filtered ``dim.noise`` must have unit
        variance (our normalisation)."""
        m = equivalent_mass(I_g1, I_g2, d_g1, d_g2)
        wn, force = math.sqrt(k_hm / m), b * k_hm
        te = dim.F_ah / dim.Omega_h**2 if dim.excitation == "force" else dim.F_ah
        rpm = dim.Omega_h * wn * 60.0 / (2.0 * math.pi * z_g1)
        damp = ({"c_h": 2.0 * dim.zeta * m * wn} if damping == "c_h"
                else {"damping_ratio": dim.zeta})
        noise = None
        if dim.noise is not None:
            noise = _torque_noise(dim, wn, force / (m * d_g1 / (2.0 * I_g1)), noise_level)
        return cls(I_g1=I_g1, I_g2=I_g2, d_g1=d_g1, d_g2=d_g2, k_hm=k_hm, b=b,
                   T_g1m=dim.F_m * force * d_g1 / 2.0, e_a=te * b, speed_rpm=rpm, z_g1=z_g1,
                   stiffness_variation=dim.stiffness_variation, noise=noise, **damp)


def _torque_noise(dim: Dimensionless, wn: float, torque_unit: float, level: str) -> TorqueNoise:
    """Inverse of :meth:`GearPhysical._noise`; ``torque_unit = 1 / kappa`` (N m)."""
    f = dim.noise
    if f.kind == "white":
        return TorqueNoise.white(psd=2.0 * (dim.noise_intensity * torque_unit) ** 2 / wn)
    if not math.isclose(f.variance, 1.0, rel_tol=1e-9):
        raise ValueError(f"the filter must have unit variance (F_s = T_w / sigma_T), "
                         f"got variance {f.variance!r}")
    sigma = dim.noise_intensity * torque_unit
    width = (f.alpha if f.kind == "first_order" else f.beta) * wn / (2.0 * math.pi)
    level_kw = {"rms": sigma} if level == "rms" else {
        "psd": 2.0 * sigma**2 / (math.pi * width)}
    if f.kind == "first_order":
        return TorqueNoise.first_order(width, **level_kw)
    return TorqueNoise.second_order(math.sqrt(f.alpha) * wn / (2.0 * math.pi), width, **level_kw)


def describe(phys: GearPhysical, excitation: str = "force") -> str:
    """A few lines: the derived equivalent mass, scales and dimensionless numbers, with units
    (what ``gearpi physical`` prints)."""
    d, s = phys.dimensionless(excitation), phys.scales()
    lines = [
        f"m_c1            = {s.m_c1:.6g} kg  (A5a)",
        f"omega_n         = {s.omega_n:.6g} rad/s = {s.frequency:.6g} Hz",
        f"mesh frequency  = {phys.Omega_bar_h / (2 * math.pi):.6g} Hz",
        f"mean mesh force = {phys.mesh_force:.6g} N  (A6)",
        f"unit of q       = b = {s.length * 1e6:.6g} um",
        f"unit of t       = 1/omega_n = {s.time * 1e3:.6g} ms",
        f"unit of dq/dt   = b omega_n = {s.velocity * 1e3:.6g} mm/s",
        f"unit of force   = b k_hm = {s.force:.6g} N",
        "dimensionless (A11):",
        f"zeta            = {d.zeta:.6g}",
        f"F_m             = {d.F_m:.6g}",
        f"F_ah            = {d.F_ah:.6g}  (excitation = {excitation!r}, c = "
        f"{1.0 if excitation == 'force' else d.Omega_h**2:.6g})",
        f"Omega_h         = {d.Omega_h:.6g}",
    ]
    if d.stiffness_variation is not None:
        lines.append(f"k_h / k_hm      = 1 -/+ {d.stiffness_variation:.6g}")
    if d.noise is not None:
        lines.append(f"noise_intensity = {d.noise_intensity:.6g}  (lambda)")
        lines += [f"noise.{k:<10s}= {v if isinstance(v, str) else format(v, '.6g')}"
                  for k, v in d.noise_values().items()]
        if s.torque is not None:
            lines.append(f"unit of F_s     = sigma_T = {s.torque:.6g} N m")
    return "\n".join(lines)


def derived_attrs(phys: GearPhysical) -> dict[str, float]:
    """Flat ``physical_*`` attributes (SI) for a result Dataset: ``m_c1`` (kg), ``omega_n``
    (rad/s), scales and the mean mesh force."""
    s = phys.scales()
    out = {"physical_m_c1_kg": s.m_c1, "physical_omega_n_rad_s": s.omega_n,
           "physical_length_unit_m": s.length, "physical_time_unit_s": s.time,
           "physical_velocity_unit_m_s": s.velocity, "physical_force_unit_N": s.force,
           "physical_mesh_frequency_Hz": phys.Omega_bar_h / (2.0 * math.pi),
           "physical_mean_mesh_force_N": phys.mesh_force}
    if s.torque is not None:
        out["physical_torque_unit_N_m"] = s.torque
    return out
