"""The wire's shape: a catenary between two anchors (a straight line when taut).

Geometry. Anchor A is at horizontal distance x = 0 and height h_a, anchor B at x = D (the
*span*) and height h_b; dh = h_b - h_a. A flexible wire of uniform weight per length w under
horizontal tension H hangs as a catenary (e.g. Irvine, *Cable Structures*, MIT Press 1981,
ch. 1; any statics text):

    z(x) = z_v + a (cosh((x - x_v) / a) - 1),          a = H / w,

with (x_v, z_v) its vertex (the lowest point of the full curve, which may lie outside the
span). The scenario gives the *mid-span sag* f: the vertical distance, at the middle of the
horizontal span x = D / 2, between the chord A-B and the wire. With k = D / (2 a) and
m = D / 2 - x_v, the two anchor conditions give

    sinh(m / a) = dh / (2 a sinh k)                                     (1)
    f = a cosh(m / a) (cosh k - 1)
      = sqrt( (D (cosh k - 1) / (2 k))^2 + (dh / 2 * tanh(k / 2))^2 )     (2)

(use cosh(A - B) + cosh(A + B) = 2 cosh A cosh B for the chord's mid height, and
cosh k - 1 = sinh k tanh(k / 2)). f grows monotonically with k, so (2) has one root k for
every f > 0, found here by bisection. The arc length is

    L = integral_0^D sqrt(1 + z'^2) dx = sqrt( (2 a sinh k)^2 + dh^2 ).            (3)

Parametrisation used by :class:`WireGeometry` (one code path for the catenary and the straight
wire): with kappa = 1 / a (0 for a straight wire) and q_A = z'(0) = tan(slope at A), the
tangent along the arc length s from A is p(s) = z'(x(s)) = q_A + kappa * s (for a catenary
dz/dx = sinh(u) and ds = a cosh(u) du, so d(sinh u) / ds = 1 / a), hence

    slope(s) = arctan(q_A + kappa s)
    z(s)     = h_a + s (2 q_A + kappa s) / (sqrt(1 + p^2) + sqrt(1 + q_A^2))
    x(s)     = log1p( kappa s (1 + (p + q_A) / (sqrt(1 + p^2) + sqrt(1 + q_A^2))) / e_A ) / kappa,
               e_A = q_A + sqrt(1 + q_A^2)
    s(x)     = q_A * 2 sinh^2(kappa x / 2) / kappa + sqrt(1 + q_A^2) * sinh(kappa x) / kappa

(x(s) = a (asinh p - asinh q_A) and z(s) = h_a + a (sqrt(1 + p^2) - sqrt(1 + q_A^2)), rewritten
free of cancellation); kappa -> 0 gives the straight line x = s cos(theta), z = h_a + s sin(theta).
For the catenary, q_A = sinh(asinh(sigma) - k) with sigma = sinh(m / a) from (1).

Convention: ``length_m`` is always the arc length, and every position on the wire used by
the simulator (0 .. length_m) is arc length from A. Given anchors (``anchor_a_xy_m`` and
``anchor_b_xy_m``), the span is their horizontal distance and the length follows from (3);
without anchors the span is solved so that (3) equals ``length_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..schema.geometry import bisect_increasing, catenary_length_m, solve_k
from ..schema.scenario import Wire

LENGTH_TOL_M = 0.01  # [m] the scenario's tolerance on a length_m that anchors also determine


@dataclass(frozen=True)
class WireGeometry:
    """The wire's vertical profile; positions ``s`` are arc length from anchor A [m].

    ``curvature_1_m`` = 1 / a (0: straight), ``slope_a_tan`` = dz/dx at A (see the module
    docstring for the formulas). Methods accept scalars or arrays and evaluate the curve's
    analytic formulas; outside [0, length_m] they extend the curve.
    """

    span_m: float
    height_a_m: float
    height_b_m: float
    sag_m: float
    length_m: float
    curvature_1_m: float
    slope_a_tan: float
    azimuth_deg: float = 90.0

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_span(cls, span_m: float, height_a_m: float, height_b_m: float, sag_m: float = 0.0,
                  azimuth_deg: float = 90.0) -> WireGeometry:
        """The wire with a given horizontal span; raises ValueError if it cannot exist."""
        if not span_m > 0.0:
            raise ValueError(f"the wire's horizontal span must be positive (got {span_m} m)")
        if sag_m < 0.0:
            raise ValueError(f"sag_m must be >= 0 (got {sag_m})")
        dh = height_b_m - height_a_m
        if sag_m == 0.0:
            kappa, q_a, length = 0.0, dh / span_m, math.hypot(span_m, dh)
        else:
            k = solve_k(span_m, dh, sag_m)
            kappa = 2.0 * k / span_m
            sigma = dh * k / (span_m * math.sinh(k))  # (1): dh / (2 a sinh k)
            q_a = math.sinh(math.asinh(sigma) - k)
            length = math.hypot(span_m * math.sinh(k) / k, dh)
        geometry = cls(float(span_m), float(height_a_m), float(height_b_m), float(sag_m), float(length),
                       float(kappa), float(q_a), float(azimuth_deg))
        lowest = geometry.lowest_point()[1]
        if lowest <= 0.0:
            raise ValueError(f"the wire would touch the ground: with sag {sag_m} m its lowest point is "
                             f"{lowest:.3f} m high (anchors at {height_a_m} m and {height_b_m} m)")
        return geometry

    @classmethod
    def from_length(cls, length_m: float, height_a_m: float, height_b_m: float, sag_m: float = 0.0,
                    azimuth_deg: float = 90.0) -> WireGeometry:
        """The wire of arc length ``length_m``: the span is solved (straight: sqrt(L^2 - dh^2))."""
        dh = height_b_m - height_a_m
        if not length_m > abs(dh):
            raise ValueError(f"wire length {length_m} m is not longer than the anchors' height difference "
                             f"{abs(dh)} m (the arc cannot be shorter than the chord)")
        if sag_m == 0.0:
            return cls.from_span(math.sqrt(length_m ** 2 - dh ** 2), height_a_m, height_b_m, 0.0, azimuth_deg)
        # L(D) at fixed sag grows with D (two hanging strands as D -> 0, L > D always): bisect
        def short(d: float) -> float:  # arc length minus the wanted length, increasing in d
            return catenary_length_m(d, dh, sag_m) - length_m

        shortest_span, longest_span = 1e-6 * length_m, length_m
        if short(shortest_span) >= 0.0:
            raise ValueError(f"a wire of length {length_m} m cannot sag {sag_m} m between anchors "
                             f"{abs(dh)} m apart in height: its length is too short for that sag")
        return cls.from_span(bisect_increasing(short, shortest_span, longest_span), height_a_m, height_b_m, sag_m,
                             azimuth_deg)

    @classmethod
    def from_wire(cls, wire: Wire) -> WireGeometry:
        """From the scenario's ``wire`` section (see the module docstring for the convention)."""
        a, b = getattr(wire, "anchor_a_xy_m", None), getattr(wire, "anchor_b_xy_m", None)
        sag = float(getattr(wire, "sag_m", 0.0))
        if a is not None and b is not None:
            span = math.hypot(b[0] - a[0], b[1] - a[1])
            geometry = cls.from_span(span, wire.height_a_m, wire.height_b_m, sag, wire.azimuth_deg)
            if abs(geometry.length_m - wire.length_m) > LENGTH_TOL_M:
                raise ValueError(f"wire.length_m = {wire.length_m} m disagrees with the arc length "
                                 f"{geometry.length_m:.3f} m of a wire with sag {sag} m between the anchors "
                                 f"({span:.3f} m apart horizontally); length_m is the length along the wire")
            return geometry
        return cls.from_length(wire.length_m, wire.height_a_m, wire.height_b_m, sag, wire.azimuth_deg)

    # ---- derived -----------------------------------------------------------------------
    @property
    def catenary_a_m(self) -> float:
        """Catenary parameter a = H / w (inf for a straight wire)."""
        return math.inf if self.curvature_1_m == 0.0 else 1.0 / self.curvature_1_m

    @property
    def vertex_x_m(self) -> float:
        """Horizontal distance from A of the catenary's vertex (z' = 0); nan if straight."""
        if self.curvature_1_m == 0.0:
            return math.nan
        return -math.asinh(self.slope_a_tan) / self.curvature_1_m

    def lowest_point(self) -> tuple[float, float]:
        """(arc length from A, height) of the wire's lowest point on [0, length_m]."""
        candidates = [0.0, self.length_m]
        if self.curvature_1_m > 0.0:
            s_vertex = -self.slope_a_tan / self.curvature_1_m  # p(s_vertex) = 0
            if 0.0 < s_vertex < self.length_m:
                candidates.append(s_vertex)
        z = self.point_at(np.array(candidates))[1]
        i = int(np.argmin(z))
        return float(candidates[i]), float(z[i])

    # ---- along the wire ----------------------------------------------------------------
    def _tangent(self, s):
        """p(s) = dz/dx at arc length ``s``: q_A + kappa s."""
        return self.slope_a_tan + self.curvature_1_m * np.asarray(s, dtype=float)

    def slope_at(self, s):
        """Slope [rad] at arc length ``s`` from A, positive rising toward B: arctan(q_A + kappa s)."""
        return np.arctan(self._tangent(s))

    def point_at(self, s):
        """(horizontal distance from A, height) [m] at arc length ``s`` from A."""
        s = np.asarray(s, dtype=float)
        q, p, kap = self.slope_a_tan, self._tangent(s), self.curvature_1_m  # q_A, p(s), kappa
        rq, rp = math.sqrt(1.0 + q * q), np.sqrt(1.0 + p * p)
        z = self.height_a_m + s * (2.0 * q + kap * s) / (rp + rq)
        e_a = q + rq if q >= 0.0 else 1.0 / (rq - q)
        c = s * (1.0 + (p + q) / (rp + rq)) / e_a  # x = log1p(kappa c) / kappa
        y = kap * c
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(y == 0.0, 1.0, np.log1p(y) / np.where(y == 0.0, 1.0, y))
        return c * ratio, z

    def s_at_x(self, x):
        """Arc length from A at horizontal distance ``x`` from A (inverse of ``point_at``'s x)."""
        x = np.asarray(x, dtype=float)
        q, kap = self.slope_a_tan, self.curvature_1_m
        t = kap * x
        with np.errstate(divide="ignore", invalid="ignore"):
            sinhc = np.where(t == 0.0, 1.0, np.sinh(t) / np.where(t == 0.0, 1.0, t))  # sinh(t) / t
            half = np.where(t == 0.0, 0.0, 2.0 * np.sinh(0.5 * t) ** 2 / np.where(t == 0.0, 1.0, t))
        return x * (q * half + math.sqrt(1.0 + q * q) * sinhc)

    def height_at_x(self, x):
        """Height [m] at horizontal distance ``x`` from A."""
        return self.point_at(self.s_at_x(x))[1]

    def points_xyz(self, s, origin_xy_m: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """(n, 3) map coordinates (x east, y north, z up) at arc lengths ``s``, A at ``origin_xy_m``."""
        x, z = self.point_at(s)
        azimuth = math.radians(self.azimuth_deg)
        return np.stack([origin_xy_m[0] + x * math.sin(azimuth), origin_xy_m[1] + x * math.cos(azimuth), z], axis=-1)


def check(wire: Wire) -> str | None:
    """The reason the scenario's wire cannot exist, or None (for the scenario's validation)."""
    try:
        WireGeometry.from_wire(wire)
    except ValueError as e:
        return str(e)
    return None
