"""A cosine the compiler can vectorise: the loading of cases C and D inside the sample loops.

``math.cos`` compiles to a call into the C library, which LLVM cannot vectorise (numba's
SVML vector maths needs an SVML-patched llvmlite, which the PyPI wheels are not), so the
reference MCS of cases C and D, whose loading ``F_ah c cos((Omega_h + lambda F_s) t)``
(eq. 5) or ``cos(Omega_h t + lambda F_s)`` (eq. 6) has a random phase at every stage of
every path, ran one path at a time around the call. :func:`cos` is plain arithmetic
(a range reduction and two polynomials, no call, no branch), so a sample loop that uses it
vectorises.

The method is the classic one of fdlibm (Sun Microsystems, 1993):

1. ``k = round(x 2/pi)`` and ``r = x - k pi/2`` with ``pi/2`` split in four parts, the
   first three of 21 bits (Cody and Waite), so that their products with ``k`` are exact for
   ``|k| < 2**32`` (``|x| <= 6.7e9``) and ``|r| <= pi/4`` carries a relative error near
   ``2**-53``;
2. ``cos(r)`` and ``sin(r)`` by fdlibm's minimax polynomials on ``[-pi/4, pi/4]`` (degree 12
   and 13, error below ``2**-58``), ``cos`` in the compensated form ``w + ((1 - w) - z/2 +
   z**2 C(z))`` with ``w = 1 - z/2``;
3. ``cos x = cos r, -sin r, -cos r, sin r`` for ``k mod 4 = 0, 1, 2, 3``, chosen by
   arithmetic (selects), not branches.

Measured against ``math.cos`` (``tests/test_trig.py``): within ``1.2e-16`` (one unit in the
last place of numbers in ``[0.5, 1)``) for ``|x| <= 6.7e9``, which holds every phase of the
paper's cases many million times over (10 t_p is a phase of about 63). Past that range the
reduction loses digits, so :func:`cos` returns NaN there rather than a wrong number (the
MCS counts a NaN path as lost, named). The MCS results of cases C and D are therefore not bit
for bit those of ``math.cos``, but the same law.
"""

from __future__ import annotations

import math

import numba as nb

# 2/pi, and pi/2 = PIO2_1 + PIO2_2 + PIO2_3 + PIO2_4: the first three carry 21 bits each, so
# their products with an integer k of up to 32 bits are exact; PIO2_4 is the rest rounded to
# a double (the split computed from 110 digits of pi with exact rationals; the remainder left
# is 1.2e-36)
TWO_OVER_PI = 6.36619772367581382433e-01
PIO2_1 = 1.570796012878418
PIO2_2 = 3.139164164167596e-07
PIO2_3 = 6.223369259164557e-14
PIO2_4 = 2.912732056093356e-20
#: the largest |x| at which the reduction keeps its accuracy (|k| < 2**32)
COS_EXACT_RANGE = 6.7e9
# 1.5 * 2**52: adding and subtracting it rounds a double of |v| < 2**51 to the nearest integer
# (ties to even) without a call, in the default rounding mode
ROUND_MAGIC = 6755399441055744.0

# fdlibm's __kernel_sin: sin r = r + r**3 (S1 + z S2 + ... + z**5 S6), z = r**2
S1 = -1.66666666666666324348e-01
S2 = 8.33333333332248946124e-03
S3 = -1.98412698298579493134e-04
S4 = 2.75573137070700676789e-06
S5 = -2.50507602534068634195e-08
S6 = 1.58969099521155010221e-10
# fdlibm's __kernel_cos: cos r = 1 - z/2 + z**2 (C1 + z C2 + ... + z**5 C6)
C1 = 4.16666666666666019037e-02
C2 = -1.38888888888741095749e-03
C3 = 2.48015872894767294178e-05
C4 = -2.75573143513906633035e-07
C5 = 2.08757232129817482790e-09
C6 = -1.13596475577881948265e-11


@nb.njit(cache=True)
def cos(x):
    """``cos(x)`` in plain arithmetic, which a sample loop can vectorise (see the module).

    Parameters
    ----------
    x : float
        The angle in radians.

    Returns
    -------
    float
        ``cos(x)``, within ``1.2e-16`` of ``math.cos(x)`` for ``|x| <=``
        :data:`COS_EXACT_RANGE`; NaN for larger or non-finite ``x``.
    """
    k = (x * TWO_OVER_PI + ROUND_MAGIC) - ROUND_MAGIC
    r = (((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3) - k * PIO2_4
    z = r * r
    sin_r = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    cos_r = w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (
        C5 + z * C6))))))
    q = int(k) & 3
    v = sin_r if q & 1 else cos_r
    v = -v if (q + 1) & 2 else v
    return v if abs(x) <= COS_EXACT_RANGE else math.nan
