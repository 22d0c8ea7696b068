"""Fossen 6-DOF rigid-body model of the BlueROV2 in plain floats.

M ν̇ + C_RB(ν) ν + C_A(ν) ν + D(ν) ν + g(η) = τ,   η̇ = J(η) ν

with M = M_RB + M_A (rigid body about the body origin with the CG offset r_g, diagonal added
mass), linear plus quadratic diagonal damping and restoring forces from weight and buoyancy at
r_g and r_b (Fossen 2011, §3 and §4). The buoyancy shrinks linearly as the hull emerges through
the surface, so a positively buoyant vehicle floats instead of leaving the water.

The integrator is semi-implicit (symplectic) Euler: ν is advanced first and the new ν moves η.
It conserves the energy of the restoring (pendulum) modes where explicit Euler would pump it
in, and all damping time constants of the published parameter sets are far longer than the
default 10 ms step. Everything is scalar float arithmetic: at six states numpy's per-call
overhead would cost more than the maths.
"""

from __future__ import annotations

import math

import numpy as np

from rovapp.sim.config import VehicleConfig

__all__ = ["BodyState", "Dynamics"]

_TWO_PI = 2.0 * math.pi


class BodyState:
    """Mutable integration state: pose η, body velocity ν and the cached rotation matrix."""

    __slots__ = (
        "p",
        "phi",
        "psi",
        "q",
        "r",
        "rot",
        "theta",
        "u",
        "v",
        "w",
        "x",
        "y",
        "z",
    )

    def __init__(
        self,
        x: float = 0.0,
        y: float = 0.0,
        z: float = 0.0,
        phi: float = 0.0,
        theta: float = 0.0,
        psi: float = 0.0,
    ) -> None:
        self.x, self.y, self.z = x, y, z
        self.phi, self.theta, self.psi = phi, theta, psi
        self.u = self.v = self.w = 0.0
        self.p = self.q = self.r = 0.0
        self.rot: tuple[float, ...] = ()
        self.update_rotation()

    def update_rotation(self) -> None:
        """Recompute the body→tank rotation matrix (row-major, 9 floats) from the angles."""
        cf, sf = math.cos(self.phi), math.sin(self.phi)
        ct, st = math.cos(self.theta), math.sin(self.theta)
        cp, sp = math.cos(self.psi), math.sin(self.psi)
        self.rot = (
            cp * ct,
            cp * st * sf - sp * cf,
            cp * st * cf + sp * sf,
            sp * ct,
            sp * st * sf + cp * cf,
            sp * st * cf - cp * sf,
            -st,
            ct * sf,
            ct * cf,
        )

    def world_velocity(self) -> tuple[float, float, float]:
        """Linear velocity in the tank frame, m/s."""
        m = self.rot
        u, v, w = self.u, self.v, self.w
        return (
            m[0] * u + m[1] * v + m[2] * w,
            m[3] * u + m[4] * v + m[5] * w,
            m[6] * u + m[7] * v + m[8] * w,
        )

    def set_world_velocity(self, vx: float, vy: float, vz: float) -> None:
        """Set the body velocity from a tank-frame linear velocity (Rᵀ v)."""
        m = self.rot
        self.u = m[0] * vx + m[3] * vy + m[6] * vz
        self.v = m[1] * vx + m[4] * vy + m[7] * vz
        self.w = m[2] * vx + m[5] * vy + m[8] * vz


class Dynamics:
    """The vehicle's equations of motion for one parameter set.

    Args:
        vehicle: mass, volume, CG/CB, inertia, added mass and damping.
        water_density: kg/m³.
        gravity: m/s².
    """

    def __init__(self, vehicle: VehicleConfig, water_density: float, gravity: float) -> None:
        m = vehicle.mass_kg
        self.mass = m
        self.weight = m * gravity
        self.buoyancy = water_density * gravity * vehicle.displaced_volume_m3
        self.rg = vehicle.cg_m
        self.rb = vehicle.cb_m
        self.inertia = vehicle.inertia_kg_m2
        self.added = vehicle.added_mass
        self.lin = vehicle.linear_damping
        self.quad = vehicle.quadratic_damping
        self.height = vehicle.size_m[2]
        self.munk = 1.0 if vehicle.munk_moment else 0.0
        xg, yg, zg = self.rg
        ix, iy, iz = self.inertia
        mrb = np.array(
            [
                [m, 0.0, 0.0, 0.0, m * zg, -m * yg],
                [0.0, m, 0.0, -m * zg, 0.0, m * xg],
                [0.0, 0.0, m, m * yg, -m * xg, 0.0],
                [0.0, -m * zg, m * yg, ix, 0.0, 0.0],
                [m * zg, 0.0, -m * xg, 0.0, iy, 0.0],
                [-m * yg, m * xg, 0.0, 0.0, 0.0, iz],
            ]
        )
        minv = np.linalg.inv(mrb + np.diag(self.added))
        # A contact force acts through the hull at the body origin with no moment of its own;
        # because M couples force to rotation (CG offset), an impulse J that changes the linear
        # velocity by Δv = A J also changes the rates by B J = (B A⁻¹) Δv. Keeping that term
        # stops a thrusting vehicle pressed on a wall from pitching up step by step.
        a_blk = minv[:3, :3]
        b_blk = minv[3:, :3]
        k = b_blk @ np.linalg.inv(a_blk)
        self._contact = tuple(tuple(float(k[i, j]) for j in range(3)) for i in range(3))
        # Row-major flat tuple: the hot loop unpacks it into locals (fastest in CPython).
        self._minv = tuple(float(minv[i, j]) for i in range(6) for j in range(6))

    def apply_contact(self, s: BodyState, du: float, dv: float, dw: float) -> None:
        """Add the rate change that goes with a contact impulse changing (u, v, w) by Δ."""
        k = self._contact
        s.p += k[0][0] * du + k[0][1] * dv + k[0][2] * dw
        s.q += k[1][0] * du + k[1][1] * dv + k[1][2] * dw
        s.r += k[2][0] * du + k[2][1] * dv + k[2][2] * dw

    def submerged_fraction(self, z: float) -> float:
        """Fraction of the hull below the surface when the body origin is at depth ``z``."""
        h = self.height
        return min(max((z + 0.5 * h) / h, 0.0), 1.0)

    def step(
        self, s: BodyState, tau: tuple[float, float, float, float, float, float], dt: float
    ) -> None:
        """Advance ``s`` by one step ``dt`` under the body wrench ``tau`` (X, Y, Z, K, M, N)."""
        u, v, w, p, q, r = s.u, s.v, s.w, s.p, s.q, s.r
        m = self.mass
        xg, yg, zg = self.rg
        xb, yb, zb = self.rb
        ix, iy, iz = self.inertia
        a = self.added
        lin, quad = self.lin, self.quad

        # Rigid-body Coriolis/centripetal about the origin with the CG offset (Fossen 3.x):
        # f = m(ω×v + ω×(ω×r_g)), t = ω×(I ω) + m r_g×(ω×v).
        wxv_x = q * w - r * v
        wxv_y = r * u - p * w
        wxv_z = p * v - q * u
        wxrg_x = q * zg - r * yg
        wxrg_y = r * xg - p * zg
        wxrg_z = p * yg - q * xg
        crb0 = m * (wxv_x + q * wxrg_z - r * wxrg_y)
        crb1 = m * (wxv_y + r * wxrg_x - p * wxrg_z)
        crb2 = m * (wxv_z + p * wxrg_y - q * wxrg_x)
        crb3 = (q * iz * r - r * iy * q) + m * (yg * wxv_z - zg * wxv_y)
        crb4 = (r * ix * p - p * iz * r) + m * (zg * wxv_x - xg * wxv_z)
        crb5 = (p * iy * q - q * ix * p) + m * (xg * wxv_y - yg * wxv_x)

        # Added-mass Coriolis with diagonal M_A: [ω×(A11 v); v×(A11 v) + ω×(A22 ω)]. The
        # v×(A11 v) part is the Munk moment; it can be switched off (see VehicleConfig).
        au, av, aw = a[0] * u, a[1] * v, a[2] * w
        ap, aq, ar = a[3] * p, a[4] * q, a[5] * r
        ca0 = q * aw - r * av
        ca1 = r * au - p * aw
        ca2 = p * av - q * au
        mk = self.munk
        ca3 = mk * (v * aw - w * av) + (q * ar - r * aq)
        ca4 = mk * (w * au - u * aw) + (r * ap - p * ar)
        ca5 = mk * (u * av - v * au) + (p * aq - q * ap)

        # Restoring forces; buoyancy scales with the submerged fraction at the surface.
        wgt = self.weight
        buo = self.buoyancy * self.submerged_fraction(s.z)
        sf, cf = math.sin(s.phi), math.cos(s.phi)
        st, ct = math.sin(s.theta), math.cos(s.theta)
        wb = wgt - buo
        g0 = wb * st
        g1 = -wb * ct * sf
        g2 = -wb * ct * cf
        gy = yg * wgt - yb * buo
        gz = zg * wgt - zb * buo
        gx = xg * wgt - xb * buo
        g3 = -gy * ct * cf + gz * ct * sf
        g4 = gz * st + gx * ct * cf
        g5 = -gx * ct * sf - gy * st

        r0 = tau[0] - crb0 - ca0 - (lin[0] + quad[0] * abs(u)) * u - g0
        r1 = tau[1] - crb1 - ca1 - (lin[1] + quad[1] * abs(v)) * v - g1
        r2 = tau[2] - crb2 - ca2 - (lin[2] + quad[2] * abs(w)) * w - g2
        r3 = tau[3] - crb3 - ca3 - (lin[3] + quad[3] * abs(p)) * p - g3
        r4 = tau[4] - crb4 - ca4 - (lin[4] + quad[4] * abs(q)) * q - g4
        r5 = tau[5] - crb5 - ca5 - (lin[5] + quad[5] * abs(r)) * r - g5
        (
            m00, m01, m02, m03, m04, m05,
            m10, m11, m12, m13, m14, m15,
            m20, m21, m22, m23, m24, m25,
            m30, m31, m32, m33, m34, m35,
            m40, m41, m42, m43, m44, m45,
            m50, m51, m52, m53, m54, m55,
        ) = self._minv  # fmt: skip
        u += dt * (m00 * r0 + m01 * r1 + m02 * r2 + m03 * r3 + m04 * r4 + m05 * r5)
        v += dt * (m10 * r0 + m11 * r1 + m12 * r2 + m13 * r3 + m14 * r4 + m15 * r5)
        w += dt * (m20 * r0 + m21 * r1 + m22 * r2 + m23 * r3 + m24 * r4 + m25 * r5)
        p += dt * (m30 * r0 + m31 * r1 + m32 * r2 + m33 * r3 + m34 * r4 + m35 * r5)
        q += dt * (m40 * r0 + m41 * r1 + m42 * r2 + m43 * r3 + m44 * r4 + m45 * r5)
        r += dt * (m50 * r0 + m51 * r1 + m52 * r2 + m53 * r3 + m54 * r4 + m55 * r5)
        s.u, s.v, s.w, s.p, s.q, s.r = u, v, w, p, q, r

        # Kinematics with the new ν (semi-implicit Euler).
        rot = s.rot
        s.x += dt * (rot[0] * u + rot[1] * v + rot[2] * w)
        s.y += dt * (rot[3] * u + rot[4] * v + rot[5] * w)
        s.z += dt * (rot[6] * u + rot[7] * v + rot[8] * w)
        tt = st / ct
        s.phi += dt * (p + sf * tt * q + cf * tt * r)
        s.theta += dt * (cf * q - sf * r)
        psi = s.psi + dt * (sf * q + cf * r) / ct
        if psi > math.pi:
            psi -= _TWO_PI
        elif psi <= -math.pi:
            psi += _TWO_PI
        s.psi = psi
        s.update_rotation()
