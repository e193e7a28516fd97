"""The wire's catenary in closed form: what the schema needs to derive ``wire.length_m`` from
the anchors, and :mod:`raccoonsim.hardware.wire` builds the wire's profile on.

The equations (1)-(3) and their derivation are in :mod:`raccoonsim.hardware.wire`'s docstring
(Irvine, *Cable Structures*, MIT Press 1981, ch. 1). Pure math over floats: no model, no schema.
"""

from __future__ import annotations

import math


def bisect_increasing(f, lo: float, hi: float, n: int = 200) -> float:
    """Root of an increasing function on [lo, hi] (f(lo) < 0 < f(hi)), to float precision."""
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if f(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def sag_of_k(k: float, span_m: float, dh_m: float) -> float:
    """Mid-span sag (2) of the catenary with k = D / (2 a)."""
    a_term = span_m * math.sinh(k) * math.tanh(0.5 * k) / (2.0 * k)  # D (cosh k - 1) / (2 k)
    return math.hypot(a_term, 0.5 * dh_m * math.tanh(0.5 * k))


def solve_k(span_m: float, dh_m: float, sag_m: float) -> float:
    """k = D / (2 a) of the catenary through both anchors with mid-span sag ``sag_m`` (> 0)."""
    def g(k: float) -> float:  # increasing in k, g(0+) = -sag
        return sag_of_k(k, span_m, dh_m) - sag_m

    lo, hi = 1e-300, 1.0
    while g(hi) < 0.0:
        lo, hi = hi, 2.0 * hi
        if hi > 700.0:  # cosh overflows: only for a span ~e^-700 times the sag
            raise ValueError(f"sag {sag_m} m is out of reach for a span of {span_m} m")
    # bisect in log k: k ranges over many decades for small sags
    return math.exp(bisect_increasing(lambda lk: g(math.exp(lk)), math.log(lo), math.log(hi)))


def catenary_length_m(span_m: float, dh_m: float, sag_m: float) -> float:
    """Arc length (3) of the wire of horizontal span ``span_m``, anchor rise ``dh_m`` and
    mid-span sag ``sag_m`` (straight chord for sag 0). The schema derives ``wire.length_m`` from anchors with it."""
    if sag_m <= 0.0:
        return math.hypot(span_m, dh_m)
    k = solve_k(span_m, dh_m, sag_m)
    return math.hypot(span_m * math.sinh(k) / k, dh_m)  # 2 a sinh k = D sinh k / k
