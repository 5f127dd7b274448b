"""Water: buoyancy of a partly immersed hull, added mass, damping and the aquatic thrusters.

Body frame FRD, world NED, the free surface at z = 0. Hydrodynamic loads follow Fossen,
M_A ν̇ + C_A(ν_r) ν_r + D(ν_r) ν_r, with ν_r the velocity relative to the water, every term
scaled by the immersed volume fraction f so that nothing jumps at the surface.

The hull is an ellipsoid (semi-axes a, b, c along body x, y, z) centred buoyancy_centre_height
above the centre of mass. A plane cuts an ellipsoid into pieces whose volume fractions and
centroids are those of the cut unit sphere mapped back (an affine map keeps both), so the
immersed fraction f = s²(3 - 2s) and the centre of buoyancy are exact for any attitude, smooth
(C¹) through full immersion, and the waterplane's righting effect appears by itself.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.kernels import kernel
from firmware_sim.vehicle.rigid_body import cross
from firmware_sim.vehicle.rotation import rotate_back
from world.terrain import smoothstep

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams


@kernel
def hull_centre_body(p: VehicleParams) -> np.ndarray:
    """Hull (and full-immersion buoyancy) centre in the body frame (m)."""
    return np.array([0.0, 0.0, -p.buoyancy_centre_height_m])


@kernel(aot="a1, a2, b1, P -> Tuple((f8, a1))")
def hull_immersion(pos: np.ndarray, rotmat: np.ndarray, wet_surface: bool, p: VehicleParams
                   ) -> tuple[float, np.ndarray]:
    """Immersed volume fraction f in [0, 1] and the centre of buoyancy (body frame, m);
    ``wet_surface`` says whether there is water at the vehicle's horizontal position."""
    centre = hull_centre_body(p)
    if not wet_surface:
        return 0.0, centre
    axes = np.array([p.hull_semi_x_m, p.hull_semi_y_m, p.hull_semi_z_m])
    down = rotmat[2, :]  # world down expressed in the body frame
    m = axes * down
    half_height = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
    depth_centre = pos[2] + down[0] * centre[0] + down[1] * centre[1] + down[2] * centre[2]
    height = min(2.0, max(0.0, 1.0 + depth_centre / half_height))  # immersed cap, sphere units
    fraction = smoothstep(height / 2.0)
    if height <= 0.0:
        return 0.0, centre
    # Centroid of a unit-sphere cap of height H lies 3(2-H)²/(4(3-H)) from the centre.
    offset = 3.0 * (2.0 - height) ** 2 / (4.0 * (3.0 - height))
    cob = centre + axes * (m / half_height) * offset
    return fraction, cob


@kernel
def point_wetness(depth: float, band: float, wet_surface: bool) -> float:
    """0 well above the surface, 1 well below, smooth over ±band around z = 0."""
    if not wet_surface:
        return 0.0
    return smoothstep((depth + band) / (2.0 * band))


@kernel
def point_depth(pos: np.ndarray, rotmat: np.ndarray, r_body: np.ndarray) -> float:
    """World z (depth below the surface, m) of a body-fixed point."""
    return float(pos[2] + rotmat[2, 0] * r_body[0] + rotmat[2, 1] * r_body[1]
                 + rotmat[2, 2] * r_body[2])


@kernel
def thruster_layout(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) thruster positions and unit force directions in the body frame: heave (+z),
    rear left and rear right (+x)."""
    pos = np.zeros((3, 3))
    axis = np.zeros((3, 3))
    pos[0, 0], pos[0, 2] = p.heave_thruster_x_m, p.heave_thruster_z_m
    axis[0, 2] = 1.0
    for i, side in ((1, -1.0), (2, 1.0)):
        pos[i, 0] = p.rear_thruster_x_m
        pos[i, 1] = side * p.rear_thruster_y_m
        pos[i, 2] = p.rear_thruster_z_m
        axis[i, 0] = 1.0
    return pos, axis


@kernel(aot="a1, a2, b1, P -> a1")
def thruster_wetness(pos: np.ndarray, rotmat: np.ndarray, wet_surface: bool, p: VehicleParams
                     ) -> np.ndarray:
    """Fraction of each aquatic thruster's force available (0 in air, 1 in water)."""
    layout, _ = thruster_layout(p)
    out = np.empty(3)
    for i in range(3):
        out[i] = point_wetness(point_depth(pos, rotmat, layout[i]), p.thruster_wet_band_m,
                               wet_surface)
    return out


@kernel
def hydro_loads(pos: np.ndarray, rotmat: np.ndarray, vel: np.ndarray, nu: np.ndarray,
                thrusts: np.ndarray, wet_surface: bool, p: VehicleParams, w: WorldParams
                ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Body-frame force (N), moment (N m) from water, and the immersed fraction.

    Includes buoyancy, the added-mass Coriolis terms, damping and the thrusters; the added
    mass itself enters the mass matrix (see ``added_mass``). Also returns each thruster's
    wetness.
    """
    force = np.zeros(3)
    moment = np.zeros(3)
    f, cob = hull_immersion(pos, rotmat, wet_surface, p)
    wet = thruster_wetness(pos, rotmat, wet_surface, p)
    layout, axis = thruster_layout(p)
    for i in range(3):
        fi = thrusts[i] * wet[i] * axis[i]
        force += fi
        moment += cross(layout[i], fi)
    if f <= 0.0:
        return force, moment, 0.0, wet
    down = rotmat[2, :]
    buoy = -w.fluid_density * w.gravity * p.hull_volume_m3 * f * down
    force += buoy
    moment += cross(cob, buoy)
    current = np.array([w.current_n, w.current_e, w.current_d])
    v_r = vel - rotate_back(rotmat, current)
    lin_a = f * np.array([p.added_mass_x_kg, p.added_mass_y_kg, p.added_mass_z_kg]) * v_r
    rot_a = f * np.array([p.added_inertia_x, p.added_inertia_y, p.added_inertia_z]) * nu
    force -= cross(nu, lin_a)
    moment -= cross(v_r, lin_a) + cross(nu, rot_a)
    d_lin = np.array([p.damping_linear_x, p.damping_linear_y, p.damping_linear_z])
    d_quad = np.array([p.damping_quadratic_x, p.damping_quadratic_y, p.damping_quadratic_z])
    force -= f * (d_lin + d_quad * np.abs(v_r)) * v_r
    moment -= f * (p.damping_angular_linear + p.damping_angular_quadratic * np.abs(nu)) * nu
    return force, moment, f, wet


@kernel
def added_mass(f: float, p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal added mass (kg) and added inertia (kg m²) at immersed fraction f."""
    lin = f * np.array([p.added_mass_x_kg, p.added_mass_y_kg, p.added_mass_z_kg])
    rot = f * np.array([p.added_inertia_x, p.added_inertia_y, p.added_inertia_z])
    return lin, rot
