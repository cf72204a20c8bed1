"""exp, log, expm1, tanh, atan2, asin, acos, tan and pow from IEEE arithmetic: one answer anywhere.

The C library builds its transcendental functions per CPU: glibc runs FMA builds of ``exp``,
``log``, ``expm1``, ``tanh``, ``atan``, ``atan2``, ``asin``, ``acos``, ``tan`` and ``pow`` where
the CPU has FMA and AVX2 and others elsewhere, and they differ in the last bits (every one of
them on 600,000 arguments, with ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``), as macOS's and
Windows' do. A closed loop amplifies a last bit into a different episode. The functions here are
written with ``+ − × ÷``, ``sqrt`` (all correctly rounded by IEEE 754), comparisons and the bits
of a float, with no fused multiply-add (numba contracts none without ``fastmath``): the same bits
wherever they run, as :mod:`quad_env.physics.trig` is for sine and cosine.

The methods are fdlibm's (Sun Microsystems, 1993; FreeBSD's ``msun``), coefficient for
coefficient: ``e_exp.c``, ``e_log.c``, ``s_expm1.c``, ``s_tanh.c``, ``s_atan.c``, ``e_atan2.c``,
``e_asin.c`` and ``e_acos.c``, each under 1 ulp of the correctly rounded value (tested against
mpmath, :data:`ULP_BOUND`). ``tan`` is sin/cos of :func:`quad_env.physics.trig.sincos`, and
``pow(a, b)`` for a > 0 is ``exp(b·log a)``, whose error grows with ``|b log a|``: within
``1 + 1.5 |b ln a|`` ulp (:func:`pow_ulp_bound`). The model raises only the turbulence scale
law's altitude term (MIL-F-8785C) to fractional powers, where ``|b ln a| ≤ 2.1``.

Each function is a compiled scalar function, callable from Python and inlined by LLVM where a
kernel calls it (:data:`quad_env.jit.kernel`).
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from quad_env.jit import kernel, select
from quad_env.physics import trig

ULP_BOUND = {"exp": 1.0, "log": 1.0, "expm1": 1.0, "tanh": 2.0, "atan": 1.0, "atan2": 2.0,
             "asin": 1.0, "acos": 1.0, "tan": 2.5}
"""Largest error, in ulp of the exact value, that the tests allow against mpmath
(``tests/quad_env/physics/test_ieee.py``); for ``pow``, :func:`pow_ulp_bound`."""


def pow_ulp_bound(a: float, b: float) -> float:
    """The error bound of :func:`pow` at (a, b) [ulp]: exp's and log's, amplified by |b ln a|."""
    return 1.0 + 1.5 * abs(b * math.log(a))


@intrinsic
def _bits(typingctx, x):
    """The IEEE 754 bits of a float64, as an int64."""
    if not isinstance(x, types.Float) or x.bitwidth != 64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(x), codegen


@intrinsic
def _float(typingctx, i):
    """The float64 with the IEEE 754 bits ``i`` (an int64)."""
    if not isinstance(i, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        v = context.cast(builder, args[0], signature.args[0], types.int64)
        return builder.bitcast(v, ir.DoubleType())

    return types.float64(i), codegen


_TWO54 = 1.80143985094819840000e16  # 2⁵⁴
_TWOM1000 = 9.33263618503218878990e-302  # 2⁻¹⁰⁰⁰
_HUGE = 1.0e300
_LN2_HI = 6.93147180369123816490e-01  # 0x3fe62e42fee00000
_LN2_LO = 1.90821492927058770002e-10  # 0x3dea39ef35793c76
_INV_LN2 = 1.44269504088896338700e00  # 0x3ff71547652b82fe
_O_THRESHOLD = 7.09782712893383973096e02
_U_THRESHOLD = -7.45133219101941108420e02


@kernel
def _scale(y: float, k: int) -> float:
    """y·2ᵏ by adding k to y's exponent (exact while the result is a normal number)."""
    return _float(_bits(y) + (k << 52))


@kernel
def _reduce(x: float, hx: int, negative: bool):
    """The reduction of |x| > ln2/2 (fdlibm's, for exp and expm1): x = k ln2 + (hi − lo).

    ``hx`` is the high word of |x|. Returns (hi, lo, k); k·ln2's high part is exact.
    """
    if hx < 0x3FF0A2B2:  # |x| < 1.5 ln2
        if negative:
            return x + _LN2_HI, -_LN2_LO, -1
        return x - _LN2_HI, _LN2_LO, 1
    k = int(_INV_LN2 * x + (-0.5 if negative else 0.5))
    t = float(k)
    return x - t * _LN2_HI, t * _LN2_LO, k


_P1, _P2 = 1.66666666666666019037e-01, -2.77777777770155933842e-03
_P3, _P4 = 6.61375632143793436117e-05, -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08


@kernel
def exp(x: float) -> float:
    """e^x (fdlibm's ``__ieee754_exp``): < 1 ulp."""
    hx = _bits(x) >> 32
    negative = hx < 0
    hx &= 0x7FFFFFFF
    if hx >= 0x40862E42:  # |x| ≥ 709.78…, inf or NaN
        if hx >= 0x7FF00000:
            if math.isnan(x):
                return x + x
            return 0.0 if negative else x
        if x > _O_THRESHOLD:
            return math.inf
        if x < _U_THRESHOLD:
            return 0.0
    k = 0
    hi = x
    lo = 0.0
    if hx > 0x3FD62E42:  # |x| > ln2 / 2: reduce by k·ln2
        hi, lo, k = _reduce(x, hx, negative)
        x = hi - lo
    elif hx < 0x3E300000:  # |x| < 2⁻²⁸
        return 1.0 + x
    t = x * x
    c = x - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    if k == 0:
        return 1.0 - ((x * c) / (c - 2.0) - x)
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi)
    if k >= -1021:
        return _scale(y, k)
    return _scale(y, k + 1000) * _TWOM1000


_LG1, _LG2 = 6.666666666666735130e-01, 3.999999999940941908e-01
_LG3, _LG4 = 2.857142874366239149e-01, 2.222219843214978396e-01
_LG5, _LG6 = 1.818357216161805012e-01, 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01


@kernel
def log(x: float) -> float:
    """Natural logarithm (fdlibm's ``__ieee754_log``): < 1 ulp; −inf at ±0, NaN below 0."""
    bits = _bits(x)
    hx = bits >> 32
    lx = bits & 0xFFFFFFFF
    k = 0
    if hx < 0x00100000:  # x < 2⁻¹⁰²², zero or negative
        if ((hx & 0x7FFFFFFF) | lx) == 0:
            return -math.inf
        if hx < 0:
            return math.nan
        k -= 54
        x *= _TWO54  # subnormal: scale up
        bits = _bits(x)
        hx = bits >> 32
        lx = bits & 0xFFFFFFFF
    if hx >= 0x7FF00000:
        return x + x
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = _float(((hx | (i ^ 0x3FF00000)) << 32) | lx)  # x or x/2, in [√2/2, √2)
    k += i >> 20
    f = x - 1.0
    dk = float(k)
    if (0x000FFFFF & (2 + hx)) < 3:  # |f| < 2⁻²⁰
        if f == 0.0:
            return 0.0 if k == 0 else dk * _LN2_HI + dk * _LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
        return f - r if k == 0 else dk * _LN2_HI - ((r - dk * _LN2_LO) - f)
    s = f / (2.0 + f)
    z = s * s
    i = hx - 0x6147A
    w = z * z
    j = 0x6B851 - hx
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    i |= j
    r = t2 + t1
    if i > 0:
        hfsq = 0.5 * f * f
        if k == 0:
            return f - (hfsq - s * (hfsq + r))
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)
    if k == 0:
        return f - s * (f - r)
    return dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f)


@kernel
def log_unit(u: float) -> float:
    """:func:`log` of a normal number 0 < u ≤ 1, without a branch: the same bits, vectorisable.

    Every case :func:`log` distinguishes for such u (|f| < 2⁻²⁰ or not, the two forms of the
    general one) is computed and the right one selected, so a loop over lanes compiles to
    SIMD code (the noise's Box–Muller, :mod:`quad_env.physics.noise`). Outside (0, 1], or for
    a subnormal u, the result is meaningless.
    """
    bits = _bits(u)
    hx = bits >> 32
    lx = bits & 0xFFFFFFFF
    k = (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = _float(((hx | (i ^ 0x3FF00000)) << 32) | lx)
    k += i >> 20
    f = x - 1.0
    dk = float(k)
    zero_k = k == 0
    # |f| < 2⁻²⁰
    r = f * f * (0.5 - 0.33333333333333333 * f)
    near = select(f == 0.0, dk * _LN2_HI + dk * _LN2_LO,
                  select(zero_k, f - r, dk * _LN2_HI - ((r - dk * _LN2_LO) - f)))
    # otherwise
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    wide = select(zero_k, f - (hfsq - s * (hfsq + r)),
                  dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f))
    narrow = select(zero_k, f - s * (f - r), dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f))
    general = select(((hx - 0x6147A) | (0x6B851 - hx)) > 0, wide, narrow)
    return select((0x000FFFFF & (2 + hx)) < 3, near, general)


_Q1, _Q2 = -3.33333333333331316428e-02, 1.58730158725481460165e-03
_Q3, _Q4 = -7.93650757867487942473e-05, 4.00821782732936239552e-06
_Q5 = -2.01099218183624371326e-07


@kernel
def expm1(x: float) -> float:
    """e^x − 1, accurate near 0 (fdlibm's ``expm1``): < 1 ulp."""
    hx = _bits(x) >> 32
    negative = hx < 0
    hx &= 0x7FFFFFFF
    if hx >= 0x4043687A:  # |x| ≥ 56 ln2
        if hx >= 0x40862E42:  # |x| ≥ 709.78…
            if hx >= 0x7FF00000:
                if math.isnan(x):
                    return x + x
                return -1.0 if negative else x
            if x > _O_THRESHOLD:
                return math.inf
        if negative:
            return -1.0
    c = 0.0
    k = 0
    if hx > 0x3FD62E42:  # |x| > ln2 / 2
        hi, lo, k = _reduce(x, hx, negative)
        x = hi - lo
        c = (hi - x) - lo
    elif hx < 0x3C900000:  # |x| < 2⁻⁵⁴
        return x
    hfx = 0.5 * x
    hxs = x * hfx
    r1 = 1.0 + hxs * (_Q1 + hxs * (_Q2 + hxs * (_Q3 + hxs * (_Q4 + hxs * _Q5))))
    t = 3.0 - r1 * hfx
    e = hxs * ((r1 - t) / (6.0 - x * t))
    if k == 0:
        return x - (x * e - hxs)
    e = x * (e - c) - c
    e -= hxs
    if k == -1:
        return 0.5 * (x - e) - 0.5
    if k == 1:
        if x < -0.25:
            return -2.0 * (e - (x + 0.5))
        return 1.0 + 2.0 * (x - e)
    if k <= -2 or k > 56:
        y = 1.0 - (e - x)
        return _scale(y, k) - 1.0 if k < 1024 else _scale(y, k - 1) * 2.0 - 1.0
    if k < 20:
        t = _float((0x3FF00000 - (0x200000 >> k)) << 32)  # 1 − 2⁻ᵏ
        y = t - (e - x)
        return _scale(y, k)
    t = _float((0x3FF - k) << 52)  # 2⁻ᵏ
    y = x - (e + t)
    y += 1.0
    return _scale(y, k)


@kernel
def tanh(x: float) -> float:
    """Tanh x (fdlibm's ``tanh``, through :func:`expm1`): < 2 ulp."""
    jx = _bits(x) >> 32
    ix = jx & 0x7FFFFFFF
    if ix >= 0x7FF00000:
        return x if math.isnan(x) else (1.0 if jx >= 0 else -1.0)
    if ix < 0x40360000:  # |x| < 22
        if ix < 0x3C800000:  # |x| < 2⁻⁵⁵
            return x * (1.0 + x)
        if ix >= 0x3FF00000:  # |x| ≥ 1
            t = expm1(2.0 * abs(x))
            z = 1.0 - 2.0 / (t + 2.0)
        else:
            t = expm1(-2.0 * abs(x))
            z = -t / (t + 2.0)
    else:
        z = 1.0
    return z if jx >= 0 else -z


_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01,
            9.82793723247329054082e-01, 1.57079632679489655800e00)
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17,
            1.39033110312309984516e-17, 6.12323399573676603587e-17)
_AT0, _AT1 = 3.33333333333329318027e-01, -1.99999999998764832476e-01
_AT2, _AT3 = 1.42857142725034663711e-01, -1.11111104054623557880e-01
_AT4, _AT5 = 9.09088713343650656196e-02, -7.69187620504482999495e-02
_AT6, _AT7 = 6.66107313738753120669e-02, -5.83357013379057348645e-02
_AT8, _AT9 = 4.97687799461593236017e-02, -3.65315727442169155270e-02
_AT10 = 1.62858201153657823623e-02


@kernel
def atan(x: float) -> float:
    """Arctangent in (−π/2, π/2) rad (fdlibm's ``atan``): < 1 ulp."""
    hx = _bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    if ix >= 0x44100000:  # |x| ≥ 2⁶⁶, inf or NaN
        if math.isnan(x):
            return x + x
        z = _ATAN_HI[3] + _ATAN_LO[3]
        return z if hx > 0 else -z
    ident = -1
    if ix < 0x3FDC0000:  # |x| < 0.4375
        if ix < 0x3E200000:  # |x| < 2⁻²⁹
            return x
    else:
        x = abs(x)
        if ix < 0x3FF30000:  # |x| < 1.1875
            if ix < 0x3FE60000:  # 7/16 ≤ |x| < 11/16
                ident = 0
                x = (2.0 * x - 1.0) / (2.0 + x)
            else:  # 11/16 ≤ |x| < 19/16
                ident = 1
                x = (x - 1.0) / (x + 1.0)
        elif ix < 0x40038000:  # |x| < 2.4375
            ident = 2
            x = (x - 1.5) / (1.0 + 1.5 * x)
        else:  # 2.4375 ≤ |x| < 2⁶⁶
            ident = 3
            x = -1.0 / x
    z = x * x
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    if ident < 0:
        return x - x * (s1 + s2)
    z = _ATAN_HI[ident] - ((x * (s1 + s2) - _ATAN_LO[ident]) - x)
    return -z if hx < 0 else z


_PI = 3.1415926535897931160e00
_PI_LO = 1.2246467991473531772e-16
_PI_O_2 = 1.5707963267948965580e00
_PI_O_4 = 7.8539816339744827900e-01


@kernel
def atan2(y: float, x: float) -> float:
    """The angle of (x, y) in [−π, π] rad (fdlibm's ``__ieee754_atan2``): < 2 ulp."""
    if math.isnan(x) or math.isnan(y):
        return x + y
    bx, by = _bits(x), _bits(y)
    hx, hy = bx >> 32, by >> 32
    ix, iy = hx & 0x7FFFFFFF, hy & 0x7FFFFFFF
    if x == 1.0:
        return atan(y)
    m = (1 if hy < 0 else 0) | (2 if hx < 0 else 0)  # 2·sign(x) + sign(y)
    if y == 0.0:
        if m <= 1:
            return y  # atan(±0, +anything) = ±0
        return _PI if m == 2 else -_PI
    if x == 0.0:
        return -_PI_O_2 if hy < 0 else _PI_O_2
    if ix == 0x7FF00000:  # x infinite
        if iy == 0x7FF00000:
            a = _PI_O_4 if m <= 1 else 3.0 * _PI_O_4
        else:
            a = 0.0 if m <= 1 else _PI
        return -a if m & 1 else a
    if iy == 0x7FF00000:
        return -_PI_O_2 if hy < 0 else _PI_O_2
    k = (iy - ix) >> 20
    if k > 60:  # |y/x| > 2⁶⁰
        z = _PI_O_2 + 0.5 * _PI_LO
    elif hx < 0 and k < -60:  # |y|/x < −2⁶⁰
        z = 0.0
    else:
        z = atan(abs(y / x))
    if m == 0:
        return z
    if m == 1:
        return -z
    if m == 2:
        return _PI - (z - _PI_LO)
    return (z - _PI_LO) - _PI


_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PIO4_HI = 7.85398163397448278999e-01
_PS0, _PS1 = 1.66666666666666657415e-01, -3.25565818622400915405e-01
_PS2, _PS3 = 2.01212532134862925881e-01, -4.00555345006794114027e-02
_PS4, _PS5 = 7.91534994289814532176e-04, 3.47933107596021167570e-05
_QS1, _QS2 = -2.40339491173441421878e00, 2.02094576023350569471e00
_QS3, _QS4 = -6.88283971605453293030e-01, 7.70381505559019352791e-02


@kernel
def _asin_ratio(t: float) -> float:
    """The rational R(t) = p(t)/q(t) of fdlibm's asin and acos."""
    p = t * (_PS0 + t * (_PS1 + t * (_PS2 + t * (_PS3 + t * (_PS4 + t * _PS5)))))
    q = 1.0 + t * (_QS1 + t * (_QS2 + t * (_QS3 + t * _QS4)))
    return p / q


@kernel
def _high_part(s: float) -> float:
    """``s`` with its low 32 bits cleared (fdlibm's ``SET_LOW_WORD(w, 0)``)."""
    return _float(_bits(s) & ~0xFFFFFFFF)


@kernel
def asin(x: float) -> float:
    """Arcsine in [−π/2, π/2] rad (fdlibm's ``__ieee754_asin``): < 1 ulp; NaN beyond ±1."""
    hx = _bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    if ix >= 0x3FF00000:  # |x| ≥ 1
        if abs(x) == 1.0:
            return x * _PIO2_HI + x * _PIO2_LO
        return math.nan
    if ix < 0x3FE00000:  # |x| < 0.5
        if ix < 0x3E400000:  # |x| < 2⁻²⁷
            return x
        return x + x * _asin_ratio(x * x)
    w = 1.0 - abs(x)
    t = w * 0.5
    r = _asin_ratio(t)
    s = math.sqrt(t)
    if ix >= 0x3FEF3333:  # |x| > 0.975
        t = _PIO2_HI - (2.0 * (s + s * r) - _PIO2_LO)
    else:
        w = _high_part(s)
        c = (t - w * w) / (s + w)
        p = 2.0 * s * r - (_PIO2_LO - 2.0 * c)
        q = _PIO4_HI - 2.0 * w
        t = _PIO4_HI - (p - q)
    return t if hx > 0 else -t


@kernel
def acos(x: float) -> float:
    """Arccosine in [0, π] rad (fdlibm's ``__ieee754_acos``): < 1 ulp; NaN beyond ±1."""
    hx = _bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    if ix >= 0x3FF00000:  # |x| ≥ 1
        if x == 1.0:
            return 0.0
        if x == -1.0:
            return _PI + 2.0 * _PIO2_LO
        return math.nan
    if ix < 0x3FE00000:  # |x| < 0.5
        if ix <= 0x3C600000:  # |x| < 2⁻⁵⁷
            return _PIO2_HI + _PIO2_LO
        return _PIO2_HI - (x - (_PIO2_LO - x * _asin_ratio(x * x)))
    if hx < 0:  # x < −0.5
        z = (1.0 + x) * 0.5
        s = math.sqrt(z)
        w = _asin_ratio(z) * s - _PIO2_LO
        return _PI - 2.0 * (s + w)
    z = (1.0 - x) * 0.5  # x > 0.5
    s = math.sqrt(z)
    df = _high_part(s)
    c = (z - df * df) / (s + df)
    w = _asin_ratio(z) * s + c
    return 2.0 * (df + w)


@kernel
def tan(x: float) -> float:
    """Tan x, x in rad: sin x / cos x of :func:`quad_env.physics.trig.sincos` (< 2.5 ulp)."""
    s, c = trig.sincos(x)
    return s / c


@kernel
def pow(a: float, b: float) -> float:  # noqa: A001 (the name the functions it replaces share)
    """a^b for a > 0 (NaN for a < 0 and a non-integer b; see the module for its accuracy).

    Whole b of size ≤ 4 multiply (exact to a rounding per factor); others are exp(b·log a).
    """
    if b == 0.0:
        return 1.0
    if b == 1.0:
        return a
    if b == 2.0:
        return a * a
    if b == 3.0:
        return a * a * a
    if a == 0.0:
        return 0.0 if b > 0 else math.inf
    if a < 0.0:
        return math.nan
    return exp(b * log(a))


@kernel
def gammainc_int(n: int, x: float) -> float:
    """The regularised lower incomplete gamma P(n, x) = e⁻ˣ Σ_{k ≥ n} xᵏ/k!, whole n ≥ 1, x ≥ 0.

    The series where x < n + 1 (no cancellation: every term is positive), else
    1 − e⁻ˣ Σ_{k < n} xᵏ/k!. NaN for x < 0 or NaN.
    """
    if not x >= 0.0:
        return math.nan
    if x == 0.0:
        return 0.0
    if x < n + 1.0:
        term = 1.0
        for k in range(1, n + 1):
            term *= x / k
        total = term
        k = n
        while term > total * 1e-18:
            k += 1
            term *= x / k
            total += term
        return total * exp(-x)
    term = 1.0
    total = 1.0
    for k in range(1, n):
        term *= x / k
        total += term
    return 1.0 - total * exp(-x)
