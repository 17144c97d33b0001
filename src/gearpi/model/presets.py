"""Published (or, where the paper only draws them, our chosen) parameter sets, kept as data.

The paper's filter values appear only in its figures. Our presets (docs/model.md, "Noise") all
have unit variance of F_s ("equal energy"): first order F1-F3 with ``alpha = 0.2, 1, 5`` and
``gamma = sqrt(2 alpha)``; second order F_alpha1-3 with ``beta = 0.5, gamma = 1`` and
``alpha = 0.25, 1, 2.25`` (same width, PSD peaks at 0.5, 1, 1.5); F_beta1-3 with
``alpha = 1.5`` and ``beta = 0.25, 0.5, 1``, ``gamma = sqrt(2 beta)`` (same peak, widths differ).
"""

from __future__ import annotations

from .noise import NoiseFilter

#: name -> (kind, alpha, beta); every preset has unit variance of F_s
FILTER_PRESETS: dict[str, tuple[str, float, float]] = {
    "F1": ("first_order", 0.2, 0.0),
    "F2": ("first_order", 1.0, 0.0),
    "F3": ("first_order", 5.0, 0.0),
    "F_alpha1": ("second_order", 0.25, 0.5),
    "F_alpha2": ("second_order", 1.0, 0.5),
    "F_alpha3": ("second_order", 2.25, 0.5),
    "F_beta1": ("second_order", 1.5, 0.25),
    "F_beta2": ("second_order", 1.5, 0.5),
    "F_beta3": ("second_order", 1.5, 1.0),
}

#: the paper's deterministic parameters (section 5.1) and noise intensity (section 5.2)
PAPER_MODEL = {"zeta": 0.05, "F_m": 0.3, "F_ah": 0.1, "Omega_h": 0.65, "noise_intensity": 0.05}
#: the paper's initial PDF, eq. (20) and section 5.1
PAPER_INITIAL = {"mean": (0.0, 0.0), "std": (0.5, 0.25)}


def filter_preset(name: str) -> NoiseFilter:
    """The unit-variance filter called ``name`` (a key of :data:`FILTER_PRESETS`).

    Parameters
    ----------
    name : str
        ``"F1"`` ... ``"F3"`` (first order), ``"F_alpha1"`` ... ``"F_beta3"`` (second order).

    Returns
    -------
    NoiseFilter
        The filter, with stationary variance 1 of F_s.

    Raises
    ------
    ValueError
        ``name`` is not a preset.
    """
    try:
        kind, alpha, beta = FILTER_PRESETS[name]
    except KeyError:
        allowed = ", ".join(FILTER_PRESETS)
        raise ValueError(f"unknown filter preset {name!r}; allowed: {allowed}") from None
    if kind == "first_order":
        return NoiseFilter.first_order_equal_energy(alpha)
    return NoiseFilter.second_order_equal_energy(alpha, beta)
