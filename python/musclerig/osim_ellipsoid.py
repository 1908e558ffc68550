"""OpenSim's WrapEllipsoid (4.6's `WrapEllipsoid::wrapLine`), in MuscleRig's own numpy code.

`ellipsoid_wrap(p1, p2, w, method)` has the contract of `osim._sphere_wrap` and friends: p1, p2 are
the segment's ends in the ellipsoid's frame (metres), `w` the `osim.WrapObject` (its `dimensions` are
the three semi-axes, `axis`/`sign` the quadrant, sign 0 for all), and the answer is
(code, r1, r2, wrap_length): code NO_WRAP=0, INSIDE=1 or MANDATORY=3 (OpenSim's WrapAction values; the
ellipsoid never answers WRAPPED=2), r1/r2 the tangent points in the ellipsoid's frame, wrap_length the
length of the surface path between them (metres).

OpenSim's rules, followed here step by step (same constants and iteration rules):

1. Everything is scaled by factor = 3 / (a + b + c) so that the numbers are near 1.
2. No wrap if an end is inside the ellipsoid (INSIDE), if the ends are seen from the centre in the
   same direction, or unless the straight line enters and leaves the ellipsoid between the ends.
3. A point c1 on the surface fixes the wrapping plane through p1, p2 and c1 (the side the path takes):
   - "axial" (Frans' technique): where the line crosses the coordinate plane normal to the axis most
     parallel to it, the nearest surface point in that elliptical cross-section;
   - "midpoint": the surface point nearest the midpoint of the line's chord through the ellipsoid;
   - "hybrid" (the default): the axial c1 when the line is nearly parallel to an axis (|cos| > 0.9),
     a "fan" c1 (the mean direction from 298 chord points to their nearest surface points) when it is
     not (|cos| <= 0.7073), and a blend between the two in between; the axial share fades out when
     its crossing lies near the chord's ends.
   With a quadrant, a c1 on the wrong side is mirrored across the quadrant's plane (and, for a c1
   from the fan, pulled toward that plane in proportion to the fan's weight).
4. The tangent points: starting at c1, a damped Gauss-Newton (Levenberg-Marquardt) search for a
   surface point in the plane whose tangent plane contains the end (`calc_tangent_point`).
5. The surface path: the plane's section of the ellipsoid from r1 to r2, sampled as a polyline of
   about 1 mm segments (at most 499) by rays from a point of the plane on the axis most normal to it
   (`distance_on_ellipsoid`); with a quadrant, a path that leaves a tangent point backwards is redone
   the long way round.

Stateless: OpenSim's wrapLine starts from the previous wrap of the same PathWrap ("previousWrap":
r1, r2, c1, sv). r1, r2 and sv never reach a length: they are overwritten on every wrap and only
returned as junk on a non-wrap. c1 does matter in one degenerate case: when the Newton iteration of
the point-to-ellipsoid solver (Graphics Gems IV, 64 steps to |f| < 1e-9) does not converge where the
"midpoint" c1 or the pure-fan c1 is projected, OpenSim keeps the previous wrap's c1 (NaN before the
path's first wrap, else the c1 of the last pose that wrapped: resetPreviousWrap leaves c1 alone). Here the projection is then finished by a robust
bisection on the same equation (`closest_point_on_ellipsoid(..., robust=True)`), i.e. the c1 OpenSim's
solver was heading for. Other non-converged projections keep, as OpenSim does, the value computed
earlier in the same call.

NaN as OpenSim: where OpenSim's arithmetic gives NaN this gives NaN too (acos of a rounded dot
product beyond +-1; a sampling ray that misses the ellipsoid because the wrapping plane barely cuts
it, as with quadrant -y at theta -0.68 in tests/osim/test_wrap_ellipsoid.py): no exception, a NaN
wrap length with code MANDATORY.

Moment arms: OpenSim's computeMomentArm for a wrapped path is the torque of a unit tension along
the segments with the tangent points held fixed, which for this heuristic differs from -dL/dq by a
few mm per rad; -dL/dq of these lengths matches OpenSim's own -dL/dq.
"""

from __future__ import annotations

import math

import numpy as np

# OpenSim's WrapAction values (the same as osim.NO_WRAP ... osim.MANDATORY; defined here so that
# osim.py can import this module at its top without a circular import).
NO_WRAP, INSIDE, WRAPPED, MANDATORY = 0, 1, 2, 3

ELLIPSOID_TINY = 1e-8        # calc_tangent_point's convergence: sum of squared residuals
MU_BLEND_MIN = 0.7073        # hybrid: at or below, 100 % fan (must exceed cos 45 deg)
MU_BLEND_MAX = 0.9           # hybrid: at or above, 100 % axial (Frans)
NUM_FAN_SAMPLES = 300        # fan: chord samples 1 .. 298 of 300
SV_BOUNDARY_BLEND = 0.3      # hybrid: the axial share fades over this fraction of the chord's ends
SEGMENT_LENGTH = 0.001       # m: the surface polyline's segment length (OpenSim assumes metres)
MAX_SEGMENTS = 499
ROUNDOFF_ERROR = 2e-13       # SIMM's EQUAL_WITHIN_ERROR
_EPS = np.finfo(float).eps

METHODS = ("hybrid", "midpoint", "axial")


# ---- small numerics ---------------------------------------------------------------------------------

def _near_zero(x: float) -> bool:
    return abs(x) <= ROUNDOFF_ERROR


def _sign(x: float) -> int:
    """SIMM's DSIGN: zero counts as positive."""
    return 1 if x >= 0.0 else -1


def _div(a: float, b: float) -> float:
    """a / b with IEEE semantics (inf or NaN instead of ZeroDivisionError)."""
    if b != 0.0:
        return a / b
    return math.nan if a == 0.0 or a != a else math.copysign(math.inf, a) * math.copysign(1.0, b)


def _sqrt(x: float) -> float:
    """sqrt with C's semantics: NaN for a negative argument (instead of ValueError)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


def _acos(x: float) -> float:
    """acos with C's semantics: NaN outside [-1, 1] (instead of ValueError)."""
    return math.acos(x) if -1.0 <= x <= 1.0 else math.nan


def _unit(v: np.ndarray) -> np.ndarray:
    """v normalised, or zero when shorter than machine epsilon (OpenSim's NormalizeOrZero)."""
    n = float(np.linalg.norm(v))
    return v / n if n >= _EPS else np.zeros(3)


# ---- nearest points (Graphics Gems IV, as OpenSim) ------------------------------------------------

def closest_point_on_ellipse(a: float, b: float, u: float, v: float) -> tuple[float, float]:
    """The point (x, y) of the ellipse (x/a)^2 + (y/b)^2 = 1 nearest (u, v), points near the axes
    handled in closed form, others by Newton's method on the secular equation (64 steps at most;
    unlike the 3-d solver the last iterate is returned even unconverged, as OpenSim does)."""
    a2, b2 = a * a, b * b
    near_x, near_y = _near_zero(u), _near_zero(v)
    if near_x and near_y:
        return ((-a if u < 0.0 else a), v) if a < b else (u, (-b if v < 0.0 else b))
    if near_x:
        if a >= b or abs(v) >= b - a2 / b:
            return u, (b if v >= 0 else -b)
        y = b2 * v / (b2 - a2)
        return a * math.sqrt(abs(1 - (y / b) ** 2)), y
    if near_y:
        if b >= a or abs(u) >= a - b2 / a:
            return (a if u >= 0 else -a), v
        x = a2 * u / (a2 - b2)
        return x, b * math.sqrt(abs(1 - (x / a) ** 2))
    a2u2, b2v2 = a2 * u * u, b2 * v * v
    t = 0.0 if (u / a) ** 2 + (v / b) ** 2 < 1.0 else max(a, b) * math.hypot(u, v)
    P = Q = 0.0
    for _ in range(64):
        P, Q = t + a2, t + b2
        f = P * P * Q * Q - a2u2 * Q * Q - b2v2 * P * P
        if abs(f) < 1e-9:
            break
        t -= _div(f, 2.0 * (P * Q * (P + Q) - a2u2 * Q - b2v2 * P))
    return _div(a2 * u, P), _div(b2 * v, Q)


def _secular_root(a2u2: float, b2v2: float, c2w2: float, a2: float, b2: float, c2: float,
                  inside: bool) -> float:
    """The root t of sum(k_i / (t + a_i^2)^2) = 1 that gives the nearest surface point, by bisection
    (the largest root: it is the one above -min(a_i^2)), robust where Newton stalls."""
    def g(t):
        return a2u2 / (t + a2) ** 2 + b2v2 / (t + b2) ** 2 + c2w2 / (t + c2) ** 2 - 1.0
    lo = -min(a2, b2, c2)
    hi = 0.0 if inside else 1.0
    while not inside and g(hi) > 0.0:
        hi *= 2.0
    lo_t = lo + 1e-300
    for _ in range(200):
        mid = 0.5 * (lo_t + hi)
        if mid in (lo_t, hi):
            break
        if g(mid) > 0.0:
            lo_t = mid
        else:
            hi = mid
    return 0.5 * (lo_t + hi)


def closest_point_on_ellipsoid(a: float, b: float, c: float, u: float, v: float, w: float,
                               special_axis: int = -1, robust: bool = False) -> np.ndarray | None:
    """The point of the ellipsoid (x/a)^2 + (y/b)^2 + (z/c)^2 = 1 nearest (u, v, w) (OpenSim's
    findClosestPoint).

    special_axis 0/1/2: solve in the elliptical cross-section normal to that axis (the point keeps
    its coordinate on it); -1: that is done anyway for a point within 2e-13 of a coordinate plane
    (the narrowest such cross-section), otherwise Newton's method on the 3-d secular equation, 64
    steps to |f| < 1e-9. Returns None when Newton does not converge (OpenSim then leaves its output
    untouched), unless `robust`: then the root is found by bisection instead."""
    a, b, c, u, v, w = float(a), float(b), float(c), float(u), float(v), float(w)
    if special_axis < 0:
        best = math.inf
        dims = (a, b, c)
        for i, x in enumerate((u, v, w)):
            if _near_zero(x):
                s = sum(dims[j] for j in range(3) if j != i)
                if best > s:
                    special_axis, best = i, s
    if special_axis == 0:
        y, z = closest_point_on_ellipse(b, c, v, w)
        return np.array([u, y, z])
    if special_axis == 1:
        z, x = closest_point_on_ellipse(c, a, w, u)
        return np.array([x, v, z])
    if special_axis == 2:
        x, y = closest_point_on_ellipse(a, b, u, v)
        return np.array([x, y, w])
    a2, b2, c2 = a * a, b * b, c * c
    a2u2, b2v2, c2w2 = a2 * u * u, b2 * v * v, c2 * w * w
    inside = (u / a) ** 2 + (v / b) ** 2 + (w / c) ** 2 < 1.0
    t = 0.0 if inside else max(a, b, c) * math.sqrt(u * u + v * v + w * w)
    for _ in range(64):
        P, Q, R = t + a2, t + b2, t + c2
        f = P * P * Q * Q * R * R - a2u2 * Q * Q * R * R - b2v2 * P * P * R * R - c2w2 * P * P * Q * Q
        if abs(f) < 1e-9:
            return np.array([_div(a2 * u, P), _div(b2 * v, Q), _div(c2 * w, R)])
        fp = 2.0 * (P * Q * R * (Q * R + P * R + P * Q) - a2u2 * Q * R * (Q + R) - b2v2 * P * R * (P + R)
                    - c2w2 * P * Q * (P + Q))
        t -= _div(f, fp)
    if not robust:
        return None
    t = _secular_root(a2u2, b2v2, c2w2, a2, b2, c2, inside)
    return np.array([a2 * u / (t + a2), b2 * v / (t + b2), c2 * w / (t + c2)])


# ---- the wrapping plane's c1 ------------------------------------------------------------------------

def _plane_point(r1: np.ndarray, r2: np.ndarray, p1p2: np.ndarray, a: np.ndarray, method: str):
    """c1 (the surface point fixing the wrapping plane) and what the quadrant rule needs: the
    method's fan weight (None: no fan share) and the axial crossing's parameter t on r1->r2.

    r1, r2: the line's entry and exit points (scaled), p1p2 = p1 - p2."""
    r1r2 = r2 - r1
    if method == "midpoint":
        sv = r1 + 0.5 * r1r2
        return closest_point_on_ellipsoid(*a, *sv, robust=True), None, 0.5
    mu = np.abs(_unit(p1p2))
    with np.errstate(divide="ignore", invalid="ignore"):   # a line parallel to a plane: inf/NaN, unused
        t = -r1 / r1r2                      # where the line crosses each coordinate plane
        t_sv = [r1 + t[i] * r1r2 for i in range(3)]
    t_c1 = [closest_point_on_ellipsoid(*a, *t_sv[i], special_axis=i) for i in range(3)]
    best = 0
    for i in (1, 2):
        if mu[i] > mu[best]:
            best = i
    mub, tb = float(mu[best]), float(t[best])
    if method == "axial":
        return t_c1[best], None, tb
    # hybrid
    c1 = None
    if mub > MU_BLEND_MIN:
        s = 1.0
        if tb < 0.0 or tb > 1.0:
            s = 0.0
        elif tb < SV_BOUNDARY_BLEND:
            s = tb / SV_BOUNDARY_BLEND
        elif tb > 1.0 - SV_BOUNDARY_BLEND:
            s = (1.0 - tb) / SV_BOUNDARY_BLEND
        if s < 1.0:
            mub = MU_BLEND_MIN + s * (mub - MU_BLEND_MIN)
    if mub > MU_BLEND_MIN:
        c1 = t_c1[best]
    if mub >= MU_BLEND_MAX:
        return c1, None, tb
    # The fan: the mean direction from chord points to their nearest surface points.
    mid = r1 + 0.5 * r1r2
    blade = t_c1[0]                         # OpenSim's scratch slot: kept when a projection fails
    total = np.zeros(3)
    for i in range(1, NUM_FAN_SAMPLES - 1):
        sv = r1 + (i / NUM_FAN_SAMPLES) * r1r2
        got = closest_point_on_ellipsoid(*a, *sv)
        if got is not None:
            blade = got
        total += _unit(blade - sv)
    fan = mid + _unit(total)
    if mub <= MU_BLEND_MIN:
        # OpenSim keeps the previous wrap's c1 when this projection fails: see the module's notes.
        return closest_point_on_ellipsoid(*a, *fan, robust=True), 1.0, tb
    tt = (mub - MU_BLEND_MIN) / (MU_BLEND_MAX - MU_BLEND_MIN)
    fan_c1 = closest_point_on_ellipsoid(*a, *fan)
    if fan_c1 is None:
        fan_c1 = t_c1[1]                    # OpenSim's scratch slot t_c1[1]
    blend = tt * c1 + (1.0 - tt) * fan_c1
    got = closest_point_on_ellipsoid(*a, *blend)
    return (got if got is not None else c1), 1.0 - tt, tb


def _apply_quadrant(c1: np.ndarray, fan_weight: float | None, axis: int, sign: int, a: np.ndarray):
    """OpenSim's quadrant rule for a c1 on the wrong side of the quadrant's plane: (the new c1, the
    tangent searches' new start point), or None when c1 is on the right side already.

    c1 is mirrored across the plane; the searches start at the mirrored point; a c1 with a fan
    share is then pulled back toward the plane by the fan's weight and put on the surface again."""
    if _sign(float(c1[axis])) == sign:
        return None
    flipped = c1.copy()
    flipped[axis] = -flipped[axis]
    # OpenSim would give an axial c1 a weight here too, but its test for "no fan weight yet"
    # (|w - (-inf)| <= 2e-13) is never true (inf - inf is NaN): an axial c1 is only mirrored.
    if fan_weight is None or fan_weight <= 0.0:
        return flipped, flipped
    w = min(fan_weight, 1.0)
    pulled = flipped.copy()
    pulled[axis] += w * (0.5 * (c1[axis] + flipped[axis]) - flipped[axis])
    got = closest_point_on_ellipsoid(*a, *pulled)
    return (got if got is not None else pulled), flipped


# ---- tangent points -----------------------------------------------------------------------------

def _tangent_residuals(r, d, p, a2, vs, vs4):
    """The tangent conditions: r in the plane, on the surface, its tangent plane (n.x + d = 0 with
    n = 2 r / a^2) through r itself and through p."""
    n = 2.0 * r / a2
    return np.array([vs @ r + vs4, float(np.sum(r * r / a2)) - 1.0, n @ r + d, n @ p + d])


def calc_tangent_point(pe: float, r: np.ndarray, p: np.ndarray, a: np.ndarray, vs: np.ndarray,
                       vs4: float) -> np.ndarray:
    """The point of the ellipsoid (scaled, centred) in the plane vs.x + vs4 = 0 whose tangent line
    reaches p, searched from r by OpenSim's damped Gauss-Newton iteration (50 steps to a squared
    residual of 1e-8; each step's damping raised x4 until the residual drops, then the step
    doubled while it keeps dropping). pe: p's ellipsoid function (|pe| < 1e-4: p is on the
    surface and is its own tangent point)."""
    if abs(pe) < 0.0001:
        return p.copy()
    r = r.astype(float).copy()
    a2 = a * a
    d = -float((2.0 * r / a2) @ r)
    ee = _tangent_residuals(r, d, p, a2, vs, vs4)
    ssq = ssqo = float(ee @ ee)
    alpha = 0.01
    up = _unit(p)                           # p - m, m being the centre
    for _ in range(50):
        if not ssq > ELLIPSOID_TINY:
            break
        D = np.empty((4, 4))                # D[i, j] = d ee[j] / d (r0, r1, r2, d)[i]
        D[:3, 0] = vs
        D[:3, 1] = 2.0 * r / a2
        D[:3, 2] = 4.0 * r / a2
        D[:3, 3] = 2.0 * p / a2
        D[3] = (0.0, 0.0, 1.0, 1.0)
        pcos = float(_unit(p - r) @ up)
        dd = 1.0 - pcos ** 100 if pcos > 0.1 else 1.0
        v = -D @ ee
        DD = D @ D.T
        diag = np.diag(DD).copy()
        vt = np.zeros(4)
        k = 0
        while ssq >= ssqo and k < 1000:     # raise the damping until a step lowers the residual
            np.fill_diagonal(DD, diag * (1.0 + alpha))
            try:
                vt = dd * (np.linalg.inv(DD) @ v) / 16.0
            except np.linalg.LinAlgError:   # singular (only with NaN input): as SimTK, NaN
                vt = np.full(4, math.nan)
            r += vt[:3]
            d += vt[3]
            ee = _tangent_residuals(r, d, p, a2, vs, vs4)
            ssqo, ssq = ssq, float(ee @ ee)
            alpha *= 4.0
            k += 1
        alpha /= 8.0
        fakt, k = 0.5, 0
        while ssq <= ssqo and k < 1000:     # then lengthen the step while it keeps lowering it
            fakt *= 2.0
            r += vt[:3] * fakt
            d += vt[3] * fakt
            ee = _tangent_residuals(r, d, p, a2, vs, vs4)
            ssqo, ssq = ssq, float(ee @ ee)
            k += 1
        r -= vt[:3] * fakt
        d -= vt[3] * fakt
        ee = _tangent_residuals(r, d, p, a2, vs, vs4)
        ssq = ssqo = float(ee @ ee)
    return r


# ---- the surface path -------------------------------------------------------------------------

def distance_on_ellipsoid(r1: np.ndarray, r2: np.ndarray, a: np.ndarray, vs: np.ndarray, vs4: float,
                          far_side: bool, factor: float) -> tuple[list, float]:
    """The surface path from r1 to r2 in the plane vs.x + vs4 = 0 (scaled coordinates): a polyline
    [r1, ..., r2] of about SEGMENT_LENGTH-long pieces (at most 499) and its length (scaled).

    Its inner points are where rays from a0 (the plane's point on the coordinate axis most normal
    to it), turned evenly from a0->r1 to a0->r2 in the plane (the long way round if `far_side`),
    leave the ellipsoid. r1 and r2 closer than SEGMENT_LENGTH: the chord."""
    chord = float(np.linalg.norm(r1 - r2))
    if chord / factor < SEGMENT_LENGTH:
        return [r1, r2], chord
    n = min(int(chord / factor / SEGMENT_LENGTH), MAX_SEGMENTS)
    k = 0
    for i in (1, 2):
        if abs(vs[i]) > abs(vs[k]):
            k = i
    a0 = np.zeros(3)
    a0[k] = _div(-vs4, float(vs[k]))
    ar1, ar2 = _unit(r1 - a0), _unit(r2 - a0)
    phi0 = _acos(float(ar1 @ ar2))
    dphi = -(2.0 * math.pi - phi0) / n if far_side else phi0 / n
    z = _unit(np.cross(ar1, ar2))
    y = np.cross(z, ar1)
    f2 = a0 / a
    cc = float(f2 @ f2) - 1.0
    pts = [r1]
    for i in range(1, n):
        phi = i * dphi
        ray = math.cos(phi) * ar1 + math.sin(phi) * y
        f1 = ray / a
        aa, bb = float(f1 @ f1), 2.0 * float(f1 @ f2)
        mu = (-bb + _sqrt(bb * bb - 4.0 * aa * cc)) / (2.0 * aa)
        pts.append(a0 + mu * ray)
    pts.append(r2)
    return pts, float(sum(np.linalg.norm(q - p) for p, q in zip(pts, pts[1:])))


# ---- the wrap ------------------------------------------------------------------------------------

# The surface polyline [r1, ..., r2] (the ellipsoid's frame, metres) of the last call that wrapped,
# for drawing the path (osim.path_polyline).
LAST_SURFACE_PATH: list = []


def ellipsoid_wrap(p1, p2, w, method: str = "hybrid"):
    """OpenSim's WrapEllipsoid::wrapLine for the segment p1-p2 (the ellipsoid's frame, metres) over
    the ellipsoid `w` (an osim.WrapObject: dimensions = semi-axes, axis/sign = quadrant).

    Returns (code, r1, r2, wrap_length): (MANDATORY, tangent points, surface path length) when the
    line crosses the ellipsoid; (INSIDE, None, None, 0.0) when an end is inside it; (NO_WRAP, None,
    None, 0.0) otherwise. method: "hybrid" (OpenSim's default), "midpoint" or "axial"."""
    method = (method or "hybrid").lower()
    if method not in METHODS:
        raise ValueError(f"WrapEllipsoid '{getattr(w, 'name', '')}': method '{method}' (hybrid, midpoint, axial)")
    dims = np.asarray(w.dimensions, float)
    if dims.shape != (3,) or not np.all(dims > 0):
        raise ValueError(f"WrapEllipsoid '{getattr(w, 'name', '')}': dimensions must be 3 positive semi-axes, "
                         f"got {tuple(w.dimensions)}")
    factor = 3.0 / float(dims.sum())
    p1 = np.asarray(p1, float) * factor
    p2 = np.asarray(p2, float) * factor
    a = dims * factor
    p1e = float(np.sum((p1 / a) ** 2)) - 1.0
    p2e = float(np.sum((p2 / a) ** 2)) - 1.0
    if p1e < -0.0001 or p2e < -0.0001:
        return INSIDE, None, None, 0.0
    if abs(float(_unit(p1) @ _unit(p2)) - 1.0) < 0.0001:   # the ends seen from the centre as one
        return NO_WRAP, None, None, 0.0
    p1p2 = p1 - p2
    f1, f2 = p1p2 / a, p2 / a
    aa, bb, cc = float(f1 @ f1), 2.0 * float(f1 @ f2), float(f2 @ f2) - 1.0
    disc = bb * bb - 4.0 * aa * cc
    if disc < 0.0:
        return NO_WRAP, None, None, 0.0
    l1, l2 = (-bb + math.sqrt(disc)) / (2.0 * aa), (-bb - math.sqrt(disc)) / (2.0 * aa)
    if not (0.0 < l1 < 1.0) or not (0.0 < l2 < 1.0):
        return NO_WRAP, None, None, 0.0
    r1, r2 = p2 + l1 * p1p2, p2 + l2 * p1p2          # where the line enters and leaves

    c1, fan_weight, t_best = _plane_point(r1, r2, p1p2, a, method)
    # Tangent searches start at c1 (keeping the path on c1's side), but for "axial" only when its
    # crossing lies within the chord; otherwise at the entry and exit points.
    if method != "axial" or 0.0 < t_best < 1.0:
        r1 = r2 = c1
    if w.sign != 0:
        moved = _apply_quadrant(c1, fan_weight, w.axis, w.sign, a)
        if moved is not None:
            c1, r1 = moved
            r2 = r1
    vs = _unit(np.cross(p1p2, p1 - c1))
    vs4 = -float(vs @ c1)
    r1 = calc_tangent_point(p1e, r1, p1, a, vs, vs4)
    r2 = calc_tangent_point(p2e, r2, p2, a, vs, vs4)
    pts, length = distance_on_ellipsoid(r1, r2, a, vs, vs4, False, factor)
    if w.sign != 0 and len(pts) > 2:
        # A path leaving a tangent point backwards (toward its end) is the wrong way round.
        if _unit(p1 - r1) @ _unit(pts[1] - r1) > 0.0 or _unit(p2 - r2) @ _unit(pts[-2] - r2) > 0.0:
            pts, length = distance_on_ellipsoid(r1, r2, a, vs, vs4, True, factor)
    LAST_SURFACE_PATH[:] = [np.asarray(p, float) / factor for p in pts]
    return MANDATORY, r1 / factor, r2 / factor, length / factor
