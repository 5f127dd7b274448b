"""Speed through the water from the rear-thrust command: the dead-reckoning aid under water.

A one-degree-of-freedom surge model of the submerged vehicle, the same first-order thrusters
and Fossen drag as the physics uses (``VehicleParams``):

    T ← T + (T_cmd − T) dt/τ_thr,       T_cmd = (u_left + u_right) · rear_thrust_max
    (m + X_u̇) u̇ = T − d_lin u − d_quad u|u|

Sway and heave are taken as zero and the water as still: the speed is through the water, so a
current moves the vehicle where this model cannot see (that, with the drag-coefficient error, is
the drift the estimator's dead-reckoned uncertainty grows with).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.fastloop import estimation as fe
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams


@dataclass(frozen=True)
class SurgeParams:
    """The surge balance's constants (SI)."""

    mass_kg: float  # rigid body plus surge added mass
    damping_linear_n_s_m: float
    damping_quadratic_kg_m: float
    rear_thrust_max_n: float
    thruster_time_constant_s: float

    @classmethod
    def from_vehicle(cls, p: VehicleParams = DEFAULT_PARAMS) -> SurgeParams:
        return cls(p.mass_kg + p.added_mass_x_kg, p.damping_linear_x, p.damping_quadratic_x,
                   p.rear_thrust_max_n, p.thruster_time_constant_s)

    def steady_speed_m_s(self, command_sum: float) -> float:
        """Steady surge speed (m/s) for (u_left + u_right)."""
        t = command_sum * self.rear_thrust_max_n
        a, b = self.damping_quadratic_kg_m, self.damping_linear_n_s_m
        s = 1.0 if t >= 0.0 else -1.0
        return s * (-b + (b * b + 4.0 * a * abs(t)) ** 0.5) / (2.0 * a) if a > 0 else t / b


class SurgeModel:
    """The model's state: combined rear thrust (N) and surge speed through the water (m/s),
    in a float64 array (``fastloop.estimation.SG_*``; its own, or a view into an estimator's
    state), stepped by the compiled ``surge_step`` with the constants array
    (``fastloop.estimation.SGK_*``)."""

    __slots__ = ("_k", "_s", "params")

    def __init__(self, params: SurgeParams, speed_m_s: float = 0.0,
                 state: np.ndarray | None = None, consts: np.ndarray | None = None) -> None:
        self.params = params
        self._s = s = np.empty(fe.SG_N) if state is None else state
        self._k = k = np.empty(fe.SGK_N) if consts is None else consts
        s[fe.SG_THRUST] = 0.0
        s[fe.SG_SPEED] = speed_m_s
        k[fe.SGK_MASS] = params.mass_kg
        k[fe.SGK_DAMPING_LINEAR] = params.damping_linear_n_s_m
        k[fe.SGK_DAMPING_QUADRATIC] = params.damping_quadratic_kg_m
        k[fe.SGK_REAR_THRUST_MAX] = params.rear_thrust_max_n
        k[fe.SGK_TIME_CONSTANT] = params.thruster_time_constant_s

    @property
    def thrust_n(self) -> float:
        return float(self._s[fe.SG_THRUST])

    @thrust_n.setter
    def thrust_n(self, value: float) -> None:
        self._s[fe.SG_THRUST] = value

    @property
    def speed_m_s(self) -> float:
        return float(self._s[fe.SG_SPEED])

    @speed_m_s.setter
    def speed_m_s(self, value: float) -> None:
        self._s[fe.SG_SPEED] = value

    def step(self, u_left: float, u_right: float, dt_s: float) -> float:
        """Advance by dt_s with the two rear commands (−1..1); returns the speed."""
        return fe.surge_step(self._s, self._k, u_left, u_right, dt_s)
