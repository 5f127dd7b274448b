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
from firmware_sim.vehicle.rigid_body import cross_tuple
from firmware_sim.vehicle.rotation import Rotmat, rotate_back_tuple
from world.terrain import smoothstep

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams



@kernel
def hull_centre_body(p: VehicleParams) -> np.ndarray:
    """Hull (and full-immersion buoyancy) centre in the body frame (m)."""
    return np.array([0.0, 0.0, -p.buoyancy_centre_height_m])


@kernel
def hull_cut(depth: float, down0: float, down1: float, down2: float, p: VehicleParams
             ) -> tuple[float, float, float, float, float]:
    """Where the surface cuts the hull of a vehicle at ``depth`` (of the centre of mass, m)
    whose body frame sees world down as ``down``, were there water: (immersed cap height in
    sphere units, in [0, 2]; the hull's half height along down, m; the axes times down)."""
    centre_z = -p.buoyancy_centre_height_m  # hull_centre_body, whose x and y are 0
    m0 = p.hull_semi_x_m * down0
    m1 = p.hull_semi_y_m * down1
    m2 = p.hull_semi_z_m * down2
    half_height = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    depth_centre = depth + down0 * 0.0 + down1 * 0.0 + down2 * centre_z
    height = min(2.0, max(0.0, 1.0 + depth_centre / half_height))  # immersed cap, sphere units
    return height, half_height, m0, m1, m2


@kernel
def hull_buoyancy(height: float, half_height: float, m0: float, m1: float, m2: float,
                  p: VehicleParams) -> tuple[float, float, float, float]:
    """The immersed fraction and the centre of buoyancy (body frame, m) of ``hull_cut``'s cut,
    in water."""
    centre_z = -p.buoyancy_centre_height_m
    fraction = smoothstep(height / 2.0)
    if height <= 0.0:
        return 0.0, 0.0, 0.0, centre_z
    # Centroid of a unit-sphere cap of height H lies 3(2-H)²/(4(3-H)) from the centre.
    offset = 3.0 * (2.0 - height) ** 2 / (4.0 * (3.0 - height))
    return (fraction,
            0.0 + p.hull_semi_x_m * (m0 / half_height) * offset,
            0.0 + p.hull_semi_y_m * (m1 / half_height) * offset,
            centre_z + p.hull_semi_z_m * (m2 / half_height) * offset)


@kernel(aot="a1, a2, b1, P -> Tuple((f8, a1))")
def hull_immersion(pos: np.ndarray, rotmat: np.ndarray, wet_surface: bool, p: VehicleParams
                   ) -> tuple[float, np.ndarray]:
    """Immersed volume fraction f in [0, 1] and the centre of buoyancy (body frame, m);
    ``wet_surface`` says whether there is water at the vehicle's horizontal position."""
    centre = hull_centre_body(p)
    if not wet_surface:
        return 0.0, centre
    height, half_height, m0, m1, m2 = hull_cut(pos[2], rotmat[2, 0], rotmat[2, 1],
                                               rotmat[2, 2], p)
    fraction, c0, c1, c2 = hull_buoyancy(height, half_height, m0, m1, m2, p)
    centre[0] = c0
    centre[1] = c1
    centre[2] = c2
    return fraction, centre


@kernel
def wetness_argument(depth: float, band: float) -> float:
    """The normalised depth whose smoothstep is ``point_wetness``: at most 0 means dry
    whether or not there is water."""
    return (depth + band) / (2.0 * band)


@kernel
def wetness(argument: float, wet_surface: bool) -> float:
    """``point_wetness`` of a point whose ``wetness_argument`` is ``argument``."""
    if not wet_surface:
        return 0.0
    return smoothstep(argument)


@kernel
def point_wetness(depth: float, band: float, wet_surface: bool) -> float:
    """0 well above the surface, 1 well below, smooth over ±band around z = 0."""
    return wetness(wetness_argument(depth, band), wet_surface)


@kernel
def point_depth(pos: np.ndarray, rotmat: np.ndarray, r_body: np.ndarray) -> float:
    """World z (depth below the surface, m) of a body-fixed point."""
    return float(pos[2] + rotmat[2, 0] * r_body[0] + rotmat[2, 1] * r_body[1]
                 + rotmat[2, 2] * r_body[2])


Triple = tuple[float, float, float]


@kernel
def thruster_layout_tuple(p: VehicleParams) -> tuple[tuple[Triple, Triple, Triple],
                                      tuple[Triple, Triple, Triple]]:
    """``thruster_layout`` as tuples of rows."""
    rx, ry, rz = p.rear_thruster_x_m, p.rear_thruster_y_m, p.rear_thruster_z_m
    pos = ((p.heave_thruster_x_m, 0.0, p.heave_thruster_z_m),
           (rx, -1.0 * ry, rz),
           (rx, 1.0 * ry, rz))
    axis = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    return pos, axis


@kernel
def thruster_layout(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) thruster positions and unit force directions in the body frame: heave (+z),
    rear left and rear right (+x)."""
    layout, directions = thruster_layout_tuple(p)
    pos = np.empty((3, 3))
    axis = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            pos[i, j] = layout[i][j]
            axis[i, j] = directions[i][j]
    return pos, axis


@kernel(aot="a1, a2, b1, P -> a1")
def thruster_wetness(pos: np.ndarray, rotmat: np.ndarray, wet_surface: bool,
                     p: VehicleParams) -> np.ndarray:
    """Fraction of each aquatic thruster's force available (0 in air, 1 in water)."""
    layout, _ = thruster_layout(p)
    out = np.empty(3)
    for i in range(3):
        out[i] = point_wetness(point_depth(pos, rotmat, layout[i]), p.thruster_wet_band_m,
                               wet_surface)
    return out


@kernel
def hydro_loads_tuple(r: Rotmat, vel: Triple, nu: Triple, thrusts: Triple, wet: Triple,
                      f: float, cob: Triple, p: VehicleParams, w: WorldParams
                      ) -> tuple[float, float, float, float, float, float]:
    """``hydro_loads``' force and moment, given the thrusters' wetness, the immersed fraction
    and the centre of buoyancy, on tuples (no arrays to allocate)."""
    f0 = f1 = f2 = 0.0
    m0 = m1 = m2 = 0.0
    layout, axis = thruster_layout_tuple(p)
    for i in range(3):
        tw = thrusts[i] * wet[i]
        a = axis[i]
        fi0, fi1, fi2 = tw * a[0], tw * a[1], tw * a[2]
        f0 += fi0
        f1 += fi1
        f2 += fi2
        c = cross_tuple(layout[i][0], layout[i][1], layout[i][2], fi0, fi1, fi2)
        m0 += c[0]
        m1 += c[1]
        m2 += c[2]
    if f <= 0.0:
        return f0, f1, f2, m0, m1, m2
    scale = -w.fluid_density * w.gravity * p.hull_volume_m3 * f
    b0, b1, b2 = scale * r[6], scale * r[7], scale * r[8]  # along world down
    f0 += b0
    f1 += b1
    f2 += b2
    c = cross_tuple(cob[0], cob[1], cob[2], b0, b1, b2)
    m0 += c[0]
    m1 += c[1]
    m2 += c[2]
    current = rotate_back_tuple(r, w.current_n, w.current_e, w.current_d)
    v0, v1, v2 = vel[0] - current[0], vel[1] - current[1], vel[2] - current[2]
    la0 = f * p.added_mass_x_kg * v0
    la1 = f * p.added_mass_y_kg * v1
    la2 = f * p.added_mass_z_kg * v2
    ra0 = f * p.added_inertia_x * nu[0]
    ra1 = f * p.added_inertia_y * nu[1]
    ra2 = f * p.added_inertia_z * nu[2]
    c = cross_tuple(nu[0], nu[1], nu[2], la0, la1, la2)
    f0 -= c[0]
    f1 -= c[1]
    f2 -= c[2]
    cv = cross_tuple(v0, v1, v2, la0, la1, la2)
    cn = cross_tuple(nu[0], nu[1], nu[2], ra0, ra1, ra2)
    m0 -= cv[0] + cn[0]
    m1 -= cv[1] + cn[1]
    m2 -= cv[2] + cn[2]
    f0 -= f * (p.damping_linear_x + p.damping_quadratic_x * abs(v0)) * v0
    f1 -= f * (p.damping_linear_y + p.damping_quadratic_y * abs(v1)) * v1
    f2 -= f * (p.damping_linear_z + p.damping_quadratic_z * abs(v2)) * v2
    da, dq = p.damping_angular_linear, p.damping_angular_quadratic
    m0 -= f * (da + dq * abs(nu[0])) * nu[0]
    m1 -= f * (da + dq * abs(nu[1])) * nu[1]
    m2 -= f * (da + dq * abs(nu[2])) * nu[2]
    return f0, f1, f2, m0, m1, m2


@kernel
def hydro_loads(pos: np.ndarray, rotmat: np.ndarray, vel: np.ndarray, nu: np.ndarray,
                thrusts: np.ndarray, wet_surface: bool, p: VehicleParams, w: WorldParams
                ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Body-frame force (N), moment (N m) from water, and the immersed fraction.

    Includes buoyancy, the added-mass Coriolis terms, damping and the thrusters; the added
    mass itself enters the mass matrix (see ``added_mass``). Also returns each thruster's
    wetness.
    """
    f, cob = hull_immersion(pos, rotmat, wet_surface, p)
    wet = thruster_wetness(pos, rotmat, wet_surface, p)
    r = (rotmat[0, 0], rotmat[0, 1], rotmat[0, 2], rotmat[1, 0], rotmat[1, 1], rotmat[1, 2],
         rotmat[2, 0], rotmat[2, 1], rotmat[2, 2])
    loads = hydro_loads_tuple(r, (vel[0], vel[1], vel[2]), (nu[0], nu[1], nu[2]),
                              (thrusts[0], thrusts[1], thrusts[2]), (wet[0], wet[1], wet[2]),
                              f, (cob[0], cob[1], cob[2]), p, w)
    force = np.empty(3)
    moment = np.empty(3)
    for i in range(3):
        force[i] = loads[i]
        moment[i] = loads[3 + i]
    return force, moment, (0.0 if f <= 0.0 else f), wet


@kernel
def added_mass(f: float, p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal added mass (kg) and added inertia (kg m²) at immersed fraction f."""
    lin = f * np.array([p.added_mass_x_kg, p.added_mass_y_kg, p.added_mass_z_kg])
    rot = f * np.array([p.added_inertia_x, p.added_inertia_y, p.added_inertia_z])
    return lin, rot
