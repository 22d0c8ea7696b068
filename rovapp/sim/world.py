"""The tank: walls, floor, surface, obstacles; sonar ray casting and collision handling.

Surfaces are numbered so that the sonar models and the ground truth share one vocabulary:
walls 1..4 clockwise seen from above starting with the north wall (1: x = L, 2: y = W,
3: x = 0, 4: y = 0), 5 the floor, 6 the water surface, 7.. the obstacles in config order.

Collisions treat the vehicle as its oriented box against the tank (the box's extent along each
tank axis) and as the box's axis-aligned bound against obstacles. Tank surfaces are half
spaces, so clamping the position cannot tunnel; obstacles are tested with the swept segment of
the step against the obstacle inflated by the vehicle's extent, so a fast vehicle cannot pass
through a thin obstacle between two steps either.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rovapp.sim.config import BoxObstacle, CylinderObstacle, TankConfig
from rovapp.sim.dynamics import BodyState

__all__ = ["FLOOR", "SURFACE", "WALL_NAMES", "RayHits", "World"]

FLOOR = 5
SURFACE = 6
#: Wall number → plane, for documentation and logs.
WALL_NAMES = {1: "north (x = L)", 2: "east (y = W)", 3: "south (x = 0)", 4: "west (y = 0)"}

_EPS = 1e-12
_CONTACT_MARGIN_M = 0.02
_INF = math.inf


class RayHits:
    """Result of casting K rays: distance, surface id and |cos| of the incidence angle."""

    __slots__ = ("all_finite", "cos_incidence", "distance", "surface")

    def __init__(
        self,
        distance: NDArray[np.float64],
        surface: NDArray[np.int64],
        cos_incidence: NDArray[np.float64],
        *,
        all_finite: bool | None = None,
    ) -> None:
        self.distance = distance
        self.surface = surface
        self.cos_incidence = cos_incidence
        #: Every ray met a surface (no ``inf`` distance); lets callers skip masking.
        self.all_finite = bool(np.isfinite(distance).all()) if all_finite is None else all_finite


class World:
    """Geometry of the tank and its obstacles.

    Args:
        tank: tank configuration.
        vehicle_half_size: half length, width and height of the vehicle's collision box, m.
    """

    def __init__(self, tank: TankConfig, vehicle_half_size: tuple[float, float, float]) -> None:
        self.tank = tank
        self.length = tank.length_x_m
        self.width = tank.width_y_m
        self.depth = tank.depth_m
        self.half = vehicle_half_size
        self.boxes: list[tuple[int, tuple[float, ...], tuple[float, ...]]] = []
        self.cylinders: list[tuple[int, float, float, float, float, float]] = []
        for k, ob in enumerate(tank.obstacles):
            sid = 7 + k
            if isinstance(ob, BoxObstacle):
                lo = tuple(c - 0.5 * s for c, s in zip(ob.center_m, ob.size_m, strict=True))
                hi = tuple(c + 0.5 * s for c, s in zip(ob.center_m, ob.size_m, strict=True))
                self.boxes.append((sid, lo, hi))
            elif isinstance(ob, CylinderObstacle):
                cx, cy = ob.center_xy_m
                top, bot = sorted((ob.z_top_m, ob.z_bottom_m))
                self.cylinders.append((sid, cx, cy, ob.radius_m, top, bot))
        self._contacts: set[int] = set()
        # Surface hit when leaving through axis a towards the low (0) or high (1) plane.
        self._surf_flat = np.array([3, 1, 4, 2, SURFACE, FLOOR], dtype=np.int64)
        self._offsets: dict[int, NDArray[np.int64]] = {}

    # ----------------------------------------------------------------- ray casting
    def cast(self, origin: tuple[float, float, float], dirs: NDArray[np.float64]) -> RayHits:
        """Cast rays from ``origin`` along the unit rows of ``dirs`` (shape (K, 3)).

        Returns:
            the first surface each ray meets. A ray from above the water meets nothing
            (distance ``inf``, surface 0): the sonar is not coupled to the water.
        """
        ox, oy, oz = origin
        k = dirs.shape[0]
        if oz < 0.0 or not (0.0 <= ox <= self.length and 0.0 <= oy <= self.width):
            return RayHits(np.full(k, np.inf), np.zeros(k, np.int64), np.zeros(k), all_finite=False)
        # Zero components would give 0 * inf = nan below; a tiny value gives a huge distance.
        d = np.where(dirs == 0.0, 1e-300, dirs)
        inv = 1.0 / d
        # Exit distance through each pair of parallel planes (origin inside): the larger root.
        # (lo - o and hi - o in plain floats: the same IEEE subtractions, without two arrays.)
        lo_o = np.array((0.0 - ox, 0.0 - oy, 0.0 - oz))
        hi_o = np.array((self.length - ox, self.width - oy, self.depth - oz))
        t_ax = np.maximum(lo_o * inv, hi_o * inv)
        axis = t_ax.argmin(axis=1)
        # The minimum is the element at the argmin: one flat take instead of a second (slow,
        # short-axis) reduction; flat takes are also much cheaper than 2-D fancy indexing.
        flat = axis + self._row_offsets(k)
        t = t_ax.ravel().take(flat)
        comp = d.ravel().take(flat)
        surf = self._surf_flat.take(2 * axis + (comp > 0.0))
        cos_i = np.abs(comp)
        for sid, lo, hi in self.boxes:
            tb, cb = _ray_box(origin, d, lo, hi)
            closer = tb < t
            if closer.any():
                t = np.where(closer, tb, t)
                surf = np.where(closer, sid, surf)
                cos_i = np.where(closer, cb, cos_i)
        for sid, cx, cy, rad, top, bot in self.cylinders:
            tc, cc = _ray_cylinder(origin, d, cx, cy, rad, top, bot)
            closer = tc < t
            if closer.any():
                t = np.where(closer, tc, t)
                surf = np.where(closer, sid, surf)
                cos_i = np.where(closer, cc, cos_i)
        # From inside the tank every ray leaves it at a finite distance; obstacles only shorten.
        return RayHits(t, surf, cos_i, all_finite=True)

    def _row_offsets(self, k: int) -> NDArray[np.int64]:
        """``3 * arange(k)``: flat index of row starts in a (k, 3) array (cached per k)."""
        off = self._offsets.get(k)
        if off is None:
            off = self._offsets[k] = 3 * np.arange(k, dtype=np.int64)
        return off

    def cast_one(
        self, origin: tuple[float, float, float], direction: tuple[float, float, float]
    ) -> tuple[float, int]:
        """One ray in plain floats (cheaper than :meth:`cast` for a single ray).

        Returns:
            (distance, surface id); ``(inf, 0)`` from above the water.
        """
        ox, oy, oz = origin
        if oz < 0.0 or not (0.0 <= ox <= self.length and 0.0 <= oy <= self.width):
            return math.inf, 0
        best, sid = math.inf, 0
        for o, dd, hi, low_id, high_id in (
            (ox, direction[0], self.length, 3, 1),
            (oy, direction[1], self.width, 4, 2),
            (oz, direction[2], self.depth, SURFACE, FLOOR),
        ):
            if dd > 0.0:
                t = (hi - o) / dd
                if t < best:
                    best, sid = t, high_id
            elif dd < 0.0:
                t = -o / dd
                if t < best:
                    best, sid = t, low_id
        if self.boxes or self.cylinders:
            hits = self.cast(origin, np.array([direction], dtype=np.float64))
            if hits.distance[0] < best:
                best, sid = float(hits.distance[0]), int(hits.surface[0])
        return best, sid

    def wall_distances(self, x: float, y: float) -> tuple[float, float, float, float]:
        """Perpendicular distances from (x, y) to walls 1..4, m."""
        return (self.length - x, self.width - y, x, y)

    # ----------------------------------------------------------------- collisions
    def reset_contacts(self) -> None:
        """Forget current contacts (after a reset)."""
        self._contacts.clear()

    def collide(self, s: BodyState, prev: tuple[float, float, float], friction: float) -> int:
        """Keep the vehicle inside the water volume and outside obstacles.

        Args:
            s: state after the physics step; corrected in place.
            prev: body origin position before the step.
            friction: fraction of the remaining (sliding) velocity removed at this step while
                in contact.

        Returns:
            the number of new contacts (surfaces touched now but not at the previous step).
        """
        rot = s.rot
        hx, hy, hz = self.half
        ex = abs(rot[0]) * hx + abs(rot[1]) * hy + abs(rot[2]) * hz
        ey = abs(rot[3]) * hx + abs(rot[4]) * hy + abs(rot[5]) * hz
        ez = abs(rot[6]) * hx + abs(rot[7]) * hy + abs(rot[8]) * hz
        if (
            not self._contacts
            and not self.boxes
            and not self.cylinders
            and ex < s.x < self.length - ex
            and ey < s.y < self.width - ey
            and s.z < self.depth - ez
        ):
            return 0  # free water: the common case, kept cheap
        touching: set[int] = set()
        vx, vy, vz = s.world_velocity()
        hit = False
        if s.x > self.length - ex:
            s.x, vx, hit = self.length - ex, min(vx, 0.0), True
            touching.add(1)
        elif s.x < ex:
            s.x, vx, hit = ex, max(vx, 0.0), True
            touching.add(3)
        if s.y > self.width - ey:
            s.y, vy, hit = self.width - ey, min(vy, 0.0), True
            touching.add(2)
        elif s.y < ey:
            s.y, vy, hit = ey, max(vy, 0.0), True
            touching.add(4)
        if s.z > self.depth - ez:
            s.z, vz, hit = self.depth - ez, min(vz, 0.0), True
            touching.add(FLOOR)
        # A vehicle resting against a surface jitters by micrometres (attitude changes its
        # extent); within a small margin an existing contact continues rather than recounts.
        was, m = self._contacts, _CONTACT_MARGIN_M
        for sid, gap in (
            (1, self.length - ex - s.x),
            (3, s.x - ex),
            (2, self.width - ey - s.y),
            (4, s.y - ey),
            (FLOOR, self.depth - ez - s.z),
        ):
            if sid in was and gap < m:
                touching.add(sid)
        for sid, lo, hi in self.boxes:
            res = _sweep_box(prev, (s.x, s.y, s.z), lo, hi, (ex, ey, ez))
            if res is not None:
                (s.x, s.y, s.z), axis = res
                vx, vy, vz = _stop_axis((vx, vy, vz), axis, prev, (s.x, s.y, s.z))
                touching.add(sid)
                hit = True
        for sid, cx, cy, rad, top, bot in self.cylinders:
            res_c = _sweep_cylinder(
                prev, (s.x, s.y, s.z), cx, cy, rad + max(ex, ey), top - ez, bot + ez
            )
            if res_c is not None:
                (s.x, s.y, s.z), (nx, ny, nz) = res_c
                vn = vx * nx + vy * ny + vz * nz
                if vn < 0.0:
                    vx, vy, vz = vx - vn * nx, vy - vn * ny, vz - vn * nz
                touching.add(sid)
                hit = True
        if hit:
            keep = 1.0 - friction
            # Friction on the wall slows the sliding motion too: "collisions stop the vehicle".
            s.set_world_velocity(vx * keep, vy * keep, vz * keep)
        new = len(touching - self._contacts)
        self._contacts = touching
        return new


def _stop_axis(
    vel: tuple[float, float, float],
    axis: int,
    prev: tuple[float, float, float],
    now: tuple[float, float, float],
) -> tuple[float, float, float]:
    v = list(vel)
    # Remove the velocity component that drove the vehicle into the face along ``axis``.
    toward = now[axis] - prev[axis]
    if toward * v[axis] >= 0.0:
        v[axis] = 0.0
    return (v[0], v[1], v[2])


def _ray_box(
    origin: tuple[float, float, float],
    d: NDArray[np.float64],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Slab test: entry distance (inf on a miss) and |cos incidence| of the entry face."""
    o = np.asarray(origin)
    t1 = (np.asarray(lo) - o) / d
    t2 = (np.asarray(hi) - o) / d
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    tin = tmin.max(axis=1)
    tout = tmax.min(axis=1)
    face = tmin.argmax(axis=1)
    ok = (tout >= tin) & (tin > 0.0)
    cos_i = np.abs(d[np.arange(d.shape[0]), face])
    return np.where(ok, tin, np.inf), cos_i


def _ray_cylinder(
    origin: tuple[float, float, float],
    d: NDArray[np.float64],
    cx: float,
    cy: float,
    rad: float,
    top: float,
    bot: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """First hit on the side of a vertical cylinder (caps ignored for sonar purposes)."""
    ox, oy, oz = origin
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    fx, fy = ox - cx, oy - cy
    a = dx * dx + dy * dy
    b = 2.0 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - rad * rad
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t = (-b - sq) / (2.0 * a)
    zh = oz + t * dz
    ok = (disc >= 0.0) & (t > 0.0) & (zh >= top) & (zh <= bot)
    hx, hy = fx + t * dx, fy + t * dy
    nrm = np.sqrt(hx * hx + hy * hy) + _EPS
    cos_i = np.abs((hx * dx + hy * dy) / nrm)
    return np.where(ok, t, np.inf), cos_i


def _sweep_box(
    p0: tuple[float, float, float],
    p1: tuple[float, float, float],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    ext: tuple[float, float, float],
) -> tuple[tuple[float, float, float], int] | None:
    """Segment p0→p1 against the box inflated by ``ext``; contact point and face axis."""
    blo = [lo[i] - ext[i] for i in range(3)]
    bhi = [hi[i] + ext[i] for i in range(3)]
    if all(blo[i] < p0[i] < bhi[i] for i in range(3)):
        # Already overlapping (e.g. reset inside): push out along the axis of least depth.
        depths = [(p0[i] - blo[i], i, blo[i]) for i in range(3)]
        depths += [(bhi[i] - p0[i], i, bhi[i]) for i in range(3)]
        _, axis, plane = min(depths)
        out = list(p1)
        out[axis] = plane
        return (out[0], out[1], out[2]), axis
    tin, tout, axis = 0.0, 1.0, -1
    for i in range(3):
        di = p1[i] - p0[i]
        if abs(di) < _EPS:
            if not blo[i] <= p0[i] <= bhi[i]:
                return None
            continue
        a, b = (blo[i] - p0[i]) / di, (bhi[i] - p0[i]) / di
        if a > b:
            a, b = b, a
        if a > tin:
            tin, axis = a, i
        tout = min(tout, b)
        if tin > tout:
            return None
    if axis < 0:
        return None
    # Stop just short of the face along the swept path; keep the free axes' motion.
    out = list(p1)
    d = p1[axis] - p0[axis]
    out[axis] = p0[axis] + tin * d - math.copysign(1e-9, d)
    return (out[0], out[1], out[2]), axis


def _sweep_cylinder(
    p0: tuple[float, float, float],
    p1: tuple[float, float, float],
    cx: float,
    cy: float,
    rad: float,
    top: float,
    bot: float,
) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
    """Segment p0→p1 against an inflated vertical cylinder; contact point and normal."""
    x1, y1, z1 = p1
    if not top < z1 < bot:
        return None
    fx, fy = x1 - cx, y1 - cy
    dist = math.hypot(fx, fy)
    x0, y0, _ = p0
    # Swept test in the plane: closest approach of the segment to the axis.
    sx, sy = x1 - x0, y1 - y0
    seg2 = sx * sx + sy * sy
    tc = 0.0 if seg2 < _EPS else max(0.0, min(1.0, ((cx - x0) * sx + (cy - y0) * sy) / seg2))
    mx, my = x0 + tc * sx - cx, y0 + tc * sy - cy
    if min(dist, math.hypot(mx, my)) >= rad:
        return None
    if dist < _EPS:
        nx, ny = 1.0, 0.0
    elif dist >= rad:
        # Passed through between steps: put it back on the entry side.
        n0 = math.hypot(x0 - cx, y0 - cy) or 1.0
        nx, ny = (x0 - cx) / n0, (y0 - cy) / n0
    else:
        nx, ny = fx / dist, fy / dist
    return (cx + nx * rad, cy + ny * rad, z1), (nx, ny, 0.0)
