"""The autopilot design as a report: trims, linear models, channels, gains, margins, steps.

``control_report`` returns plain JSON-serialisable data (every key is documented in
docs/control.md, "Report keys"); ``format_control_report`` prints it as text tables. Complex
numbers are [re, im] pairs; an infinite margin (no crossover) is null.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from firmware_sim.control.design import (
    CHANNELS,
    GM_REQUIRED_DB,
    PM_REQUIRED_DEG,
    RATE_HZ,
    channel_leak,
    channel_plant,
    design_gains,
    operating_models,
)
from firmware_sim.control.linearize import ERROR_STATE_NAMES, INPUT_NAMES, OperatingPoint
from firmware_sim.control.lti import to_transfer_function
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.rotation import quat_to_euler
from world.world import World

SCHEMA = "amphib-sitl/control-report/1"


def _pair(z: complex) -> list[float]:
    return [float(z.real), float(z.imag)]


def _sorted_eigenvalues(A: np.ndarray) -> list[list[float]]:
    ev = np.linalg.eigvals(np.asarray(A))
    ev = ev[np.lexsort((ev.imag, ev.real))]
    # Round-off below 1e-9 is not a physical mode: report exact zeros as zeros.
    return [[0.0 if abs(e.real) < 1e-9 else float(e.real),
             0.0 if abs(e.imag) < 1e-9 else float(e.imag)] for e in ev]


def _operating_point(op: OperatingPoint, A: np.ndarray, B: np.ndarray) -> dict[str, Any]:
    x = np.asarray(op.x)
    return {
        "description": op.description,
        "position_ned_m": [float(v) for v in x[0:3]],
        "euler_rad": [float(v) for v in quat_to_euler(np.ascontiguousarray(x[3:7]))],
        "rotor_speeds_rad_s": [float(v) for v in x[13:17]],
        "thrusts_n": [float(v) for v in x[17:20]],
        "input": [float(v) for v in op.u],
        "trim_residual": float(op.residual),
        "A_shape": list(np.shape(A)),
        "B_shape": list(np.shape(B)),
        "eigenvalues": _sorted_eigenvalues(A),
    }


def control_report(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None
                   ) -> dict[str, Any]:
    """Everything the design computed, as JSON-serialisable data (see docs/control.md)."""
    models = operating_models(p, world)
    gains = design_gains(p, world)
    ops = {
        "hover": _operating_point(models.hover, models.air.linear.A, models.air.linear.B),
        "depth_hold": _operating_point(models.dive, models.water.linear.A,
                                       models.water.linear.B),
    }
    channels: dict[str, Any] = {}
    for ch in CHANNELS:
        model = models.air if ch.regime == "air" else models.water
        plants = {}
        for i, lv in enumerate(ch.levels):
            num, den = to_transfer_function(channel_plant(model, ch, i))
            plants[lv.loop] = {"measurement": lv.measurement, "num": num, "den": den}
        channels[ch.name] = {
            "regime": ch.regime,
            "operating_point": "hover" if ch.regime == "air" else "depth_hold",
            "input": model.input_names[ch.input_index],
            "states": [ERROR_STATE_NAMES[i] for i in ch.states],
            "leak": channel_leak(model, ch),
            "plants": plants,
        }
    loops: dict[str, Any] = {}
    notes: list[str] = [
        f"channel {name}: coupled to states outside it (leak {ch['leak']:.3g}); its transfer "
        "functions neglect that coupling" for name, ch in channels.items()
        if ch["leak"] > 1e-6]
    for g in gains.loops():
        a = g.analysis
        loops[g.name] = {
            "regime": g.regime,
            "channel": next(ch.name for ch in CHANNELS
                            if g.name in (lv.loop for lv in ch.levels)),
            "kind": g.kind,
            "measurement": g.measurement,
            "input_unit": g.input_unit,
            "output_unit": g.output_unit,
            "gains": {
                "kp": g.kp, "ki": g.ki, "kd": g.kd,
                "derivative_filter_rad_s": g.derivative_filter_rad_s,
                "reference_weight": g.reference_weight,
                "reference_filter_rad_s": g.reference_filter_rad_s,
                "output_min": g.output_min, "output_max": g.output_max,
                "integrator_limit": g.integrator_limit,
                "feedforward": g.feedforward,
                "command_sign": g.command_sign,
            },
            "target": {
                "method": g.target.method,
                "omega_rad_s": g.target.omega_rad_s,
                "zeta": g.target.zeta,
                "real_pole_rad_s": g.target.real_pole_rad_s,
                "zero_ratio": g.target.zero_ratio,
            },
            "plant": {"num": list(a.plant_num), "den": list(a.plant_den)},
            "placed_poles": [_pair(z) for z in a.placed_poles],
            "prefilter_poles": [_pair(z) for z in a.prefilter_poles],
            "closed_loop_poles": [_pair(z) for z in a.closed_loop_poles],
            "gain_margin_db": a.gain_margin_db,
            "phase_crossover_rad_s": a.phase_crossover_rad_s,
            "phase_margin_deg": a.phase_margin_deg,
            "gain_crossover_rad_s": a.gain_crossover_rad_s,
            "delay_margin_s": a.delay_margin_s,
            "rise_time_s": a.rise_time_s,
            "overshoot_pct": a.overshoot_pct,
            "settling_time_s": a.settling_time_s,
            "margins_ok": a.margins_ok,
        }
        if not a.margins_ok:
            notes.append(f"{g.name}: margins below GM {GM_REQUIRED_DB:g} dB / PM "
                         f"{PM_REQUIRED_DEG:g}° (GM {_num(a.gain_margin_db, '.1f')} dB, PM "
                         f"{_num(a.phase_margin_deg, '.1f')}°) with its targets: not achieved")
    return {
        "schema": SCHEMA,
        "rate_hz": RATE_HZ,
        "requirements": {"gain_margin_db": GM_REQUIRED_DB, "phase_margin_deg": PM_REQUIRED_DEG},
        "error_state": list(ERROR_STATE_NAMES),
        "inputs": list(INPUT_NAMES),
        "feedforward": {
            "hover_thrust_n": gains.hover_thrust_n,
            "heave_trim_n": gains.heave_trim_n,
            "net_buoyancy_n": gains.net_buoyancy_n,
        },
        "operating_points": ops,
        "channels": channels,
        "loops": loops,
        "all_margins_ok": all(v["margins_ok"] for v in loops.values()),
        "notes": notes,
    }


def _num(v: float | None, fmt: str = ".3g") -> str:
    if v is None:
        return "inf"
    return format(v, fmt)


def _poly(c: list[float]) -> str:
    """A polynomial in s, highest power first, as text."""
    n = len(c) - 1
    terms = []
    for i, v in enumerate(c):
        if v == 0.0:
            continue
        power = n - i
        s = "" if power == 0 else ("s" if power == 1 else f"s^{power}")
        coef = f"{v:.4g}"
        terms.append(coef if not s else (s if coef == "1" else f"{coef} {s}"))
    return " + ".join(terms).replace("+ -", "- ") if terms else "0"


def _eig_text(ev: list[list[float]]) -> str:
    parts = []
    for re_, im in ev:
        if im < 0.0:
            continue  # conjugates shown once, as ±
        parts.append(f"{re_:.4g}" if im == 0.0 else f"{re_:.4g}±{im:.4g}j")
    return ", ".join(parts)


def format_control_report(report: dict[str, Any]) -> str:
    """A readable text version of ``control_report``."""
    req = report["requirements"]
    lines = [f"Control design report (autopilot at {report['rate_hz']:g} Hz; required GM > "
             f"{req['gain_margin_db']:g} dB, PM > {req['phase_margin_deg']:g}°)", ""]
    ff = report["feedforward"]
    lines.append(f"Feed-forwards: hover thrust {ff['hover_thrust_n']:.4g} N, heave trim "
                 f"{ff['heave_trim_n']:.4g} N (cancels net buoyancy {ff['net_buoyancy_n']:.4g} N)")
    lines.append("")
    for name, op in report["operating_points"].items():
        lines.append(f"Operating point {name}: {op['description']}")
        lines.append(f"  input {[round(v, 4) for v in op['input']]}, trim residual "
                     f"{op['trim_residual']:.1e}, A {op['A_shape'][0]}x{op['A_shape'][1]}, "
                     f"B {op['B_shape'][0]}x{op['B_shape'][1]}")
        lines.append(f"  eigenvalues (1/s): {_eig_text(op['eigenvalues'])}")
    lines += ["", "Channel plants (physical, from the mixer input, no delay):"]
    for cname, ch in report["channels"].items():
        lines.append(f"  {cname} ({ch['regime']}, input {ch['input']}, leak {ch['leak']:.1e})")
        for loop, tf in ch["plants"].items():
            lines.append(f"    {loop:<17} ({_poly(tf['num'])}) / ({_poly(tf['den'])})")
    lines += ["", "Loops (kp, ki, kd in the loop's output per input unit; tr 10-90 %, OS "
              "overshoot, ts 2 % settling; ωc gain crossover):"]
    header = (f"  {'loop':<17}{'kind':<5}{'kp':>10}{'ki':>10}{'kd':>10}{'GM dB':>8}"
              f"{'PM °':>7}{'ωc':>7}{'tr s':>8}{'OS %':>7}{'ts s':>7}  ok")
    lines.append(header)
    lines.append("  " + "-" * (len(header) - 2))
    for name, lp in report["loops"].items():
        g = lp["gains"]
        lines.append(
            f"  {name:<17}{lp['kind']:<5}{g['kp']:>10.4g}{g['ki']:>10.4g}{g['kd']:>10.4g}"
            f"{_num(lp['gain_margin_db'], '.1f'):>8}{_num(lp['phase_margin_deg'], '.1f'):>7}"
            f"{_num(lp['gain_crossover_rad_s'], '.3g'):>7}{lp['rise_time_s']:>8.3f}"
            f"{lp['overshoot_pct']:>7.1f}{lp['settling_time_s']:>7.2f}  "
            f"{'yes' if lp['margins_ok'] else 'NO'}")
    lines += ["", "Loop details (units: measurement -> command; limits bound the total command):"]
    for name, lp in report["loops"].items():
        g = lp["gains"]
        dominant = [p for p in lp["closed_loop_poles"] if p[1] >= 0.0]
        dominant = sorted(dominant, key=lambda p: math.hypot(*p))[:4]
        pole_txt = ", ".join(f"{p[0]:.3g}" if p[1] == 0.0 else f"{p[0]:.3g}±{p[1]:.3g}j"
                             for p in dominant)
        extra = []
        if g["derivative_filter_rad_s"]:
            extra.append(f"D filter {g['derivative_filter_rad_s']:g} rad/s")
        if g["reference_weight"] < 1.0:
            extra.append(f"ref prefilter b {g['reference_weight']:.3g}, z "
                         f"{g['reference_filter_rad_s']:.3g} rad/s")
        if g["feedforward"]:
            extra.append(f"feed-forward {g['feedforward']:.4g}")
        if g["command_sign"] < 0.0:
            extra.append("inner ref = -output")
        lines.append(f"  {name}: {lp['measurement']} [{lp['input_unit']}] -> "
                     f"{lp['output_unit']}, limits [{g['output_min']:.4g}, "
                     f"{g['output_max']:.4g}], |I| <= {g['integrator_limit']:.3g}"
                     + (f"; {'; '.join(extra)}" if extra else ""))
        lines.append(f"      slowest poles {pole_txt}; delay margin "
                     f"{_num(lp['delay_margin_s'], '.3g')} s")
    if report["notes"]:
        lines += ["", "Notes:"] + [f"  {n}" for n in report["notes"]]
    else:
        lines += ["", "Every loop meets the margin requirements."]
    return "\n".join(lines)
