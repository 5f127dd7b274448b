"""One axis of the position filter: a linear Kalman filter on (position, velocity, accel bias).

    ṗ = v,   v̇ = a_meas − b + n_a,   ḃ = n_b       (world frame, one axis)

driven by the accelerometer's specific force rotated into the world plus gravity. Over a span T
the transition is F = [[1, T, −T²/2], [0, 1, −T], [0, 0, 1]] and the process noise

    Q = q_a [[T³/3, T²/2, 0], [T²/2, T, 0], [0, 0, 0]]
      + q_b [[T⁵/20, T⁴/8, −T³/6], [T⁴/8, T³/3, −T²/2], [−T³/6, −T²/2, T]]

(the exact integral for white accelerometer noise of density q_a and a random-walk bias of
density q_b). Because the model is time-invariant, propagating the covariance once over
T = Σ dt is exactly the same as propagating it at every IMU step: the state moves at 400 Hz,
the covariance only before a measurement and every ``cov_period`` (≈50 Hz), which is most of
why an update costs a few microseconds. Measurements are scalar (position or velocity), with
an innovation gate; a run of rejected measurements resets the axis to them.
"""

from __future__ import annotations

import numpy as np

from firmware_sim.fastloop import estimation as fe


def _entry(index: int, doc: str) -> property:
    def get(self: Axis) -> float:
        return float(self._s[index])

    def put(self: Axis, value: float) -> None:
        self._s[index] = value

    return property(get, put, doc=doc)


class Axis:
    """State and symmetric covariance (six entries) of one axis, in a float64 array (layout
    ``fastloop.estimation.AX_*``): its own, or a view into an estimator's state (``state``).
    The filter's arithmetic is the compiled kernels ``axis_propagate``,
    ``axis_update_position`` and ``axis_update_velocity``, which the estimator's kernels
    call too."""

    __slots__ = ("_s",)

    p = _entry(fe.AX_P, "position (m)")
    v = _entry(fe.AX_V, "velocity (m/s)")
    b = _entry(fe.AX_B, "accelerometer bias (m/s²)")
    P00 = _entry(fe.AX_P00, "covariance entry")
    P01 = _entry(fe.AX_P01, "covariance entry")
    P02 = _entry(fe.AX_P02, "covariance entry")
    P11 = _entry(fe.AX_P11, "covariance entry")
    P12 = _entry(fe.AX_P12, "covariance entry")
    P22 = _entry(fe.AX_P22, "covariance entry")

    def __init__(self, p: float = 0.0, v: float = 0.0, var_p: float = 1e4, var_v: float = 1e2,
                 var_b: float = 0.01, state: np.ndarray | None = None) -> None:
        self._s = s = np.empty(fe.AX_N) if state is None else state
        s[:] = 0.0
        s[fe.AX_P], s[fe.AX_V] = p, v
        s[fe.AX_P00], s[fe.AX_P11], s[fe.AX_P22] = var_p, var_v, var_b

    @property
    def state(self) -> np.ndarray:
        """The state array (``fastloop.estimation.AX_*``)."""
        return self._s

    @property
    def rejected(self) -> int:
        """Measurements rejected in a row."""
        return int(self._s[fe.AX_REJECTED])

    @rejected.setter
    def rejected(self, value: int) -> None:
        self._s[fe.AX_REJECTED] = value

    def propagate(self, T: float, qa: float, qb: float) -> None:
        """Covariance over the span T (s): P ← F P Fᵀ + Q."""
        fe.axis_propagate(self._s, T, qa, qb)

    def update_position(self, z: float, var: float, gate: float, reset_after: int) -> bool:
        """Fuse a position measurement of variance ``var``; False if gated out."""
        return fe.axis_update_position(self._s, z, var, gate, float(reset_after)) != 0.0

    def update_velocity(self, z: float, var: float, gate: float, reset_after: int) -> bool:
        """Fuse a velocity measurement of variance ``var``; False if gated out."""
        return fe.axis_update_velocity(self._s, z, var, gate, float(reset_after)) != 0.0

    def reset_position(self, z: float, var: float) -> None:
        s = self._s
        s[fe.AX_P] = z
        s[fe.AX_P00], s[fe.AX_P01], s[fe.AX_P02] = var, 0.0, 0.0

    def reset_velocity(self, z: float, var: float) -> None:
        s = self._s
        s[fe.AX_V] = z
        s[fe.AX_P11], s[fe.AX_P01], s[fe.AX_P12] = var, 0.0, 0.0
