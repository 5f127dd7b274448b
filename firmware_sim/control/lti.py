"""Small linear-systems toolkit for the autopilot design: state space, PID, margins, steps.

Everything is continuous time and single input. Systems are kept in state-space form (never
multiplied out into polynomials, which lose precision at the orders a full cascade reaches);
transfer functions are produced only for reporting, from minimal zeros/poles/gain, so scipy
never sees round-off in leading coefficients (its ``BadCoefficients`` warning).

Sign convention: negative feedback. For a controller C(s) and plant G(s) the loop transfer
function is L(s) = C(s) G(s), the closed loop y/r = C G / (1 + C G) for a one-degree-of-freedom
controller. The PID used here is two-degree-of-freedom: D acts on the measurement only (so a
step in the reference does not kick the actuator), filtered at N rad/s, and the reference may
pass through a first-order lead-lag prefilter F(s) = b + (1 - b) z/(s + z) (DC gain 1):

    r_f = F(s) r,   u = kp (r_f - y) + ki ∫(r_f - y) dt - kd s N / (s + N) y

The feedback part C(s) = kp + ki/s + kd s N / (s + N) defines the loop, its margins and its
closed-loop poles. With z = ki/kp the prefilter cancels the PI zero and the reference sees
b kp s + ki instead (classical set-point weighting b), but the integrator never has to hold a
share of the reference, which matters for absolute references such as depth or heading.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from scipy import signal

# scipy is imported where it is used (step responses, invariant zeros, reports): a running
# vehicle with cached gains never loads it.


@dataclass(frozen=True)
class StateSpaceModel:
    """ẋ = A x + B u, y = C x + D u; u scalar (B is (n, 1)), y of any length (C is (m, n)).

    ``E`` (n_chain, n) maps this system's state onto the physical channel state it contains
    (0/1 entries; zero columns for delay and controller states), so that outer loops can be
    appended to a closed inner loop.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray

    @property
    def order(self) -> int:
        return int(self.A.shape[0])


def pade_delay(delay_s: float) -> StateSpaceModel:
    """First-order Padé e^{-sT} ≈ (1 - sT/2)/(1 + sT/2) = -1 + (4/T)/(s + 2/T)."""
    a = 2.0 / delay_s
    return StateSpaceModel(A=np.array([[-a]]), B=np.array([[1.0]]), C=np.array([[2.0 * a]]),
                           D=np.array([[-1.0]]), E=np.zeros((0, 1)))


def delayed_plant(A: np.ndarray, B: np.ndarray, C: np.ndarray, delay: StateSpaceModel | None,
                  E: np.ndarray) -> StateSpaceModel:
    """The plant (A, B, C, 0) driven through ``delay`` (series: u -> delay -> plant)."""
    n = A.shape[0]
    B = B.reshape(n, 1)
    if delay is None:
        return StateSpaceModel(A=A, B=B, C=C, D=np.zeros((C.shape[0], 1)), E=E)
    nd = delay.order
    A_s = np.block([[A, B @ delay.C], [np.zeros((nd, n)), delay.A]])
    B_s = np.vstack([B @ delay.D, delay.B])
    C_s = np.hstack([C, np.zeros((C.shape[0], nd))])
    E_s = np.hstack([E, np.zeros((E.shape[0], nd))])
    return StateSpaceModel(A=A_s, B=B_s, C=C_s, D=np.zeros((C.shape[0], 1)), E=E_s)


@dataclass(frozen=True)
class PidTerms:
    """kp (out/in), ki (out/(in s)), kd (out s/in), derivative filter N (rad/s), reference
    prefilter weight b and corner z (rad/s); b = 1 means no prefilter."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    n: float = 0.0
    b: float = 1.0
    z: float = 0.0

    def feedback(self, s: np.ndarray | complex) -> np.ndarray | complex:
        """C(s) = kp + ki/s + kd s N/(s + N), the part of the controller in the loop."""
        c = self.kp + 0.0 * s
        if self.ki:
            c = c + self.ki / s
        if self.kd:
            c = c + self.kd * s * self.n / (s + self.n)
        return c


def pid_state_space(t: PidTerms) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Ac, Bc, Cc, Dc) of the 2-DOF PID, inputs (r, y), output u; states only for the terms
    in use: the prefilter's low-pass xf, the integral xi of r_f - y, the measurement's
    low-pass xd (which tracks -y) for the derivative."""
    prefilter = t.b < 1.0 and t.z > 0.0
    b = t.b if prefilter else 1.0
    names = [k for k, used in (("f", prefilter), ("i", bool(t.ki)), ("d", bool(t.kd))) if used]
    n = len(names)
    ix = {k: i for i, k in enumerate(names)}
    Ac, Bc, Cc = np.zeros((n, n)), np.zeros((n, 2)), np.zeros((1, n))
    Dc = np.array([[t.kp * b, -t.kp]])
    if prefilter:  # ẋf = z (r - xf), r_f = b r + (1 - b) xf
        f = ix["f"]
        Ac[f, f] = -t.z
        Bc[f, 0] = t.z
        Cc[0, f] = t.kp * (1.0 - b)
    if t.ki:  # ẋi = r_f - y
        i = ix["i"]
        Bc[i] = [b, -1.0]
        if prefilter:
            Ac[i, ix["f"]] = 1.0 - b
        Cc[0, i] = t.ki
    if t.kd:  # ẋd = N (-y - xd), u += kd N (-y - xd)
        d = ix["d"]
        Ac[d, d] = -t.n
        Bc[d, 1] = -t.n
        Cc[0, d] = -t.kd * t.n
        Dc[0, 1] -= t.kd * t.n
    return Ac, Bc, Cc, Dc


def close_loop(plant: StateSpaceModel, output: np.ndarray, terms: PidTerms) -> StateSpaceModel:
    """Close the PID ``terms`` around y = output @ x of a strictly proper ``plant``.

    Returns the closed loop with input r (the new reference), the same outputs C as the plant
    and E extended with zeros for the controller states.
    """
    Ac, Bc, Cc, Dc = pid_state_space(terms)
    n, nc = plant.order, Ac.shape[0]
    cy = output.reshape(1, n)
    Bp = plant.B
    A = np.block([
        [plant.A + Bp @ (Dc[:, 1:2] @ cy), Bp @ Cc],
        [Bc[:, 1:2] @ cy, Ac],
    ])
    B = np.vstack([Bp * Dc[0, 0], Bc[:, 0:1]])
    C = np.hstack([plant.C, np.zeros((plant.C.shape[0], nc))])
    E = np.hstack([plant.E, np.zeros((plant.E.shape[0], nc))])
    return StateSpaceModel(A=A, B=B, C=C, D=np.zeros((C.shape[0], 1)), E=E)


def append_states(inner: StateSpaceModel, chain_A: np.ndarray, chain_B: np.ndarray,
                  new: list[int], input_gain: float = 1.0) -> StateSpaceModel:
    """Extend ``inner`` by the chain states ``new`` (indices into the chain), coupled through
    the chain's A both ways; the reference of ``inner`` is scaled by ``input_gain``.

    The chain's actuator input must not drive the new states directly (chain_B[new] == 0):
    outer states are kinematic/dynamic consequences of inner ones.
    """
    if np.any(np.abs(chain_B[new]) > 1e-9 * max(1.0, float(np.max(np.abs(chain_B))))):
        raise ValueError("outer-loop states must not be driven by the actuator directly")
    k = len(new)
    E_new = np.zeros((chain_A.shape[0], k))
    for j, i in enumerate(new):
        E_new[i, j] = 1.0
    A = np.block([
        [inner.A, inner.E.T @ chain_A[:, new]],
        [chain_A[new, :] @ inner.E, chain_A[np.ix_(new, new)]],
    ])
    B = np.vstack([inner.B * input_gain, np.zeros((k, 1))])
    E = np.hstack([inner.E, E_new])
    C = np.zeros((0, A.shape[0]))
    return StateSpaceModel(A=A, B=B, C=C, D=np.zeros((0, 1)), E=E)


def with_output(sys: StateSpaceModel, rows: np.ndarray) -> StateSpaceModel:
    """The same system with outputs rows (m, n_chain) @ E x."""
    rows = np.atleast_2d(rows)
    C = rows @ sys.E
    return StateSpaceModel(A=sys.A, B=sys.B, C=C, D=np.zeros((C.shape[0], 1)), E=sys.E)


def frequency_response(sys: StateSpaceModel, w: np.ndarray, output: int = 0) -> np.ndarray:
    """H(jω) = C (jωI - A)⁻¹ B + D for one output, ω in rad/s (batched solves, exact for
    defective A such as integrator chains)."""
    n = sys.order
    s = 1j * np.asarray(w, dtype=float)
    M = s[:, None, None] * np.eye(n)[None, :, :] - sys.A[None, :, :]
    rhs = np.broadcast_to(sys.B.astype(complex), (len(w), n, 1))
    x = np.linalg.solve(M, rhs)[:, :, 0]
    h: npt.NDArray[np.complex128] = x @ sys.C[output] + sys.D[output, 0]
    return h


def evaluate_tf(sys: StateSpaceModel, s: complex, output: int = 0) -> complex:
    """G(s) at one complex frequency s (rad/s)."""
    n = sys.order
    x = np.linalg.solve(s * np.eye(n) - sys.A, sys.B[:, 0].astype(complex))
    return complex(sys.C[output] @ x + sys.D[output, 0])


@dataclass(frozen=True)
class Margins:
    """Stability margins of a loop transfer function L(jω).

    gain_margin_db: smallest upper gain margin (at phase crossovers with |L| < 1), None if
    the phase never crosses -180° there (infinite). phase_margin_deg: smallest over all gain
    crossovers, None if |L| never crosses 1. Frequencies in rad/s; delay margin in s
    (PM / ω_gc, the extra pure delay the loop tolerates).
    """

    gain_margin_db: float | None
    phase_crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None
    delay_margin_s: float | None


def margins(L: np.ndarray, w: np.ndarray) -> Margins:
    """Gain and phase margins from a dense frequency response L(jω) on the grid w (rad/s).

    Crossovers are found by sign changes on the grid and located by linear interpolation in
    log ω. The phase is unwrapped and anchored at the lowest frequency in (-270°, 90°], which
    is right for loops with up to two integrators.
    """
    logw = np.log(w)
    mag_db = 20.0 * np.log10(np.abs(L))
    phase = np.degrees(np.unwrap(np.angle(L)))
    phase -= 360.0 * np.ceil((phase[0] - 90.0) / 360.0)
    # gain crossovers
    pm, wgc = None, None
    idx = np.nonzero(np.sign(mag_db[:-1]) != np.sign(mag_db[1:]))[0]
    for i in idx:
        f = mag_db[i] / (mag_db[i] - mag_db[i + 1])
        wc = float(np.exp(logw[i] + f * (logw[i + 1] - logw[i])))
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        m = float((ph + 180.0) % 360.0)
        m = m - 360.0 if m > 180.0 else m
        if pm is None or m < pm:
            pm, wgc = m, wc
    # phase crossovers: phase = -180 - 360 k
    gm, wpc = None, None
    band = np.floor((phase + 180.0) / 360.0)
    idx = np.nonzero(band[:-1] != band[1:])[0]
    for i in idx:
        target = -180.0 + 360.0 * max(band[i], band[i + 1])
        f = (phase[i] - target) / (phase[i] - phase[i + 1])
        wc = float(np.exp(logw[i] + f * (logw[i + 1] - logw[i])))
        g = -(mag_db[i] + f * (mag_db[i + 1] - mag_db[i]))
        if g > 0.0 and (gm is None or g < gm):
            gm, wpc = float(g), wc
    delay = None if (pm is None or wgc is None) else float(np.radians(pm) / wgc)
    return Margins(gain_margin_db=gm, phase_crossover_rad_s=wpc, phase_margin_deg=pm,
                   gain_crossover_rad_s=wgc, delay_margin_s=delay)


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step response of a closed loop: rise time 10-90 % (s), overshoot (% of the final
    value), 2 % settling time (s), final value (dimensionless for a unity-gain loop)."""

    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    final_value: float


def step_metrics(sys: StateSpaceModel, output: int = 0, n_points: int = 6000) -> StepMetrics:
    """Step metrics of a stable closed loop, simulated with scipy.signal.step on a horizon of
    ten time constants of its slowest pole."""
    from scipy import signal

    poles = np.linalg.eigvals(sys.A)
    slowest = float(np.min(np.abs(poles.real)))
    t_end = min(10.0 / max(slowest, 1e-3), 600.0)
    t = np.linspace(0.0, t_end, n_points)
    lti = signal.StateSpace(sys.A, sys.B, sys.C[output:output + 1], sys.D[output:output + 1])
    _, y = signal.step(lti, T=t)
    final = float(-(sys.C[output] @ np.linalg.solve(sys.A, sys.B[:, 0])))
    y = y / final
    rise = _crossing(t, y, 0.9) - _crossing(t, y, 0.1)
    overshoot = max(0.0, float(np.max(y)) - 1.0) * 100.0
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    settle = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else 0.0
    return StepMetrics(rise_time_s=float(rise), overshoot_pct=overshoot,
                       settling_time_s=settle, final_value=final)


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time y reaches ``level`` (linear interpolation)."""
    i = int(np.argmax(y >= level))
    if i == 0:
        return float(t[0])
    f = (level - y[i - 1]) / (y[i] - y[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def zeros_poles_gain(sys: StateSpaceModel, output: int = 0, cancel_tol: float = 1e-7
                     ) -> tuple[np.ndarray, np.ndarray, float]:
    """Minimal (zeros, poles, gain) of one output.

    Poles are the eigenvalues of A, zeros the finite invariant zeros (generalised eigenvalues
    of the Rosenbrock pencil [[A, B], [C, D]] - s [[I, 0], [0, 0]]); a zero within cancel_tol
    (relative) of a pole cancels it, which removes the exact pole-zero pairs that prefilters
    and cascades create. The gain is matched at a real frequency beyond every root.
    """
    from scipy import linalg

    A, B = sys.A, sys.B
    C, D = sys.C[output:output + 1], sys.D[output:output + 1]
    n = A.shape[0]
    lam = list(np.linalg.eigvals(A))
    M = np.block([[A, B], [C, D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    z = linalg.eigvals(M, N)
    bound = 1e9 * (1.0 + max((abs(v) for v in lam), default=0.0))
    zeros = [complex(v) for v in z if np.isfinite(v) and abs(v) < bound]
    poles = []
    for p in lam:
        d = [abs(zz - p) for zz in zeros]
        if d and min(d) <= cancel_tol * (1.0 + abs(p)):
            zeros.pop(int(np.argmin(d)))
        else:
            poles.append(complex(p))
    zeros_a, poles_a = np.array(zeros, dtype=complex), np.array(poles, dtype=complex)
    s0 = 1.0 + 2.0 * float(np.max(np.abs(np.concatenate([lam, zeros_a])), initial=1.0))
    g = evaluate_tf(sys, s0, output)
    gain = g * np.prod(s0 - poles_a) / np.prod(s0 - zeros_a)
    return zeros_a, poles_a, float(np.real(gain))


def to_transfer_function(sys: StateSpaceModel, output: int = 0
                         ) -> tuple[list[float], list[float]]:
    """(num, den) of the minimal transfer function of one output, highest power first, den
    monic. Built from zeros, poles and gain (not from ss2tf), so there is no round-off in
    leading coefficients and scipy's TransferFunction accepts it without BadCoefficients;
    coefficients below 1e-12 of the polynomial's largest are round-off and set to zero."""
    zeros, poles, gain = zeros_poles_gain(sys, output)

    def poly(roots: np.ndarray, k: float) -> list[float]:
        c = k * np.real(np.poly(roots)) if roots.size else np.array([k])
        c = np.where(np.abs(c) < 1e-12 * np.max(np.abs(c)), 0.0, c)
        return [float(v) for v in c]

    return poly(zeros, gain), poly(poles, 1.0)


def transfer_function(sys: StateSpaceModel, output: int = 0) -> signal.TransferFunction:
    """The minimal transfer function of one output as a scipy.signal.TransferFunction."""
    from scipy import signal

    num, den = to_transfer_function(sys, output)
    return signal.TransferFunction(num, den)
