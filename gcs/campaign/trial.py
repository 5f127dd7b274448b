"""One trial: fly the plan once in lockstep under the conditions drawn for its index.

``run_trial(task)`` is what every worker of every engine runs. It loads the plan, draws the
trial's conditions (``gcs.campaign.conditions.draw``), builds the vehicle the plan describes
with them (``gcs.lockstep.config_for_plan``: the packs fitted at their factor of the plan's
capacity, the mass at its factor; the world's current and fluid replaced), schedules the
drawn radio faults at simulated time 0 on the lockstep fault client, flies the plan with the
sequencer and turns its ``FlightSummary`` into a ``TrialRecord``.

A pack at a factor below 1 is "a pack at 90 % of its label": the vehicle's BATT_CAPACITY
(BATT2_CAPACITY) is set back to the plan's declared capacity, the label the ground station's
pre-flight checks, while the pack the physics drains is the smaller one.

The minimum link margin per band is sampled from the vehicle's own band channels
(``BandChannel.link_state()``, the budget the channel delivers frames by, active degradations
included) once a second of simulated time, both directions, the worse taken: the cheapest
source that is the truth, not what the ground station infers from RADIO_STATUS. Only while
the band's antenna is out of the water: under water a radio is dark by design, hundreds of
dB below its sensitivity, which says no more than the dark periods do (None: never out of
the water). A blackout does not lower the margin (it cuts the link whatever the budget):
the dark periods count it.

Anything our code raises becomes an ``infrastructure`` record with the exception's first
line; a trial never raises.
"""

from __future__ import annotations

import asyncio
import functools
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.campaign.conditions import Conditions, VarySpec, draw
from gcs.campaign.record import TrialRecord

if TYPE_CHECKING:  # (imported where used: a worker imports only what its trial needs)
    from gcs.lockstep import Lockstep
    from gcs.sequencer import FlightSummary
    from missions.model import Plan

__all__ = ["DIE_ON_TRIAL_ENV", "TrialTask", "infrastructure_record", "run_trial"]

#: Test-only: "3" makes the worker running trial 3 on its first attempt die (``os._exit``);
#: "3:always" on every attempt. The engines' tests use it to kill a worker for real.
DIE_ON_TRIAL_ENV = "AMPHIB_CAMPAIGN_TEST_DIE_ON_TRIAL"
_MARGIN_PERIOD_S = 1.0
_BANDS = ("2g4", "40m")
_PACKS = (("aerial", "0", "lipo_capacity_mah", "BATT_CAPACITY", "aerial_battery_mah"),
          ("aquatic", "1", "nimh_capacity_mah", "BATT2_CAPACITY", "aquatic_battery_mah"))


@dataclass(frozen=True)
class TrialTask:
    """What a worker needs to fly trial ``trial`` (picklable, small): the plan's file, the
    campaign seed, the vary spec, where to write the trial's tlogs (a directory, or None for
    none) and which attempt this is (the engine sets 2 on the retry)."""

    plan_path: str
    campaign_seed: int
    trial: int
    vary: VarySpec
    tlog_dir: str | None = None
    attempt: int = 1


@functools.lru_cache(maxsize=4)
def _plan(path: str) -> Plan:
    import missions
    return missions.load(path)


@functools.lru_cache(maxsize=4)
def _estimated_s(path: str) -> float:
    import missions
    est = missions.estimate(_plan(path))
    return max((p.start_time_s + p.duration_s for p in est.phases), default=0.0)


def conditions_for(task: TrialTask) -> Conditions:
    return draw(task.vary, task.campaign_seed, task.trial, duration_s=_estimated_s(task.plan_path))


def infrastructure_record(task: TrialTask, reason: str, wall_s: float = 0.0,
                          plan_name: str | None = None) -> TrialRecord:
    """The record of a trial that could not be run (not a mission result)."""
    conditions: dict[str, Any] = {}
    faults: list[dict[str, Any]] = []
    try:
        drawn = conditions_for(task)
        conditions, faults = drawn.as_dict(), [dict(f) for f in drawn.faults]
        plan_name = plan_name or _plan(task.plan_path).metadata.name
    except Exception:  # the record must be made whatever failed
        pass
    return TrialRecord(plan=plan_name or Path(task.plan_path).stem,
                       campaign_seed=task.campaign_seed, trial=task.trial,
                       conditions=conditions, faults=faults, outcome="infrastructure",
                       reason=reason, wall_s=round(wall_s, 3), attempt=task.attempt)


def _maybe_die(task: TrialTask) -> None:
    """The test-only hook (``DIE_ON_TRIAL_ENV``): this worker process dies now."""
    value = os.environ.get(DIE_ON_TRIAL_ENV)
    if not value:
        return
    index, _, mode = value.partition(":")
    if index.strip() == str(task.trial) and (task.attempt == 1 or mode == "always"):
        os._exit(1)


def run_trial(task: TrialTask) -> TrialRecord:
    """Fly ``task``'s trial; its record (never raises)."""
    _maybe_die(task)
    start = time.perf_counter()
    try:
        record = _fly(task)
    except Exception as exc:  # our failure is a record, not a crash
        text = str(exc).strip().splitlines()
        return infrastructure_record(task, f"{type(exc).__name__}: {text[0] if text else ''}"
                                     .rstrip(": "), time.perf_counter() - start)
    return replace(record, wall_s=round(time.perf_counter() - start, 3), attempt=task.attempt)


def _fitted_mah(declared: float, factor: float) -> int:
    """The pack fitted, whole mAh (the battery monitor's capacity is an integer), >= 1."""
    return max(1, round(declared * factor))


def _params(plan: Plan, conditions: Conditions) -> dict[str, str]:
    from firmware_sim.vehicle.params import build_params
    vehicle = plan.vehicles[0] if plan.vehicles else None
    params: dict[str, str] = {}
    if vehicle is not None:
        params["lipo_capacity_mah"] = str(_fitted_mah(vehicle.aerial_battery_mah,
                                                      conditions.aerial_pack_factor))
        params["nimh_capacity_mah"] = str(_fitted_mah(vehicle.aquatic_battery_mah,
                                                      conditions.aquatic_pack_factor))
    if conditions.mass_factor != 1.0:
        params["mass_kg"] = repr(build_params({}).mass_kg * conditions.mass_factor)
    return params


def _fly(task: TrialTask) -> TrialRecord:
    from gcs import lockstep
    from gcs.sequencer import fly
    from world.fluids import fluid as fluid_preset

    plan = _plan(task.plan_path)
    conditions = conditions_for(task)
    config = lockstep.config_for_plan(plan, seed=conditions.sitl_seed,
                                      params=_params(plan, conditions))
    world = config.world
    assert world is not None
    current = conditions.current_ned_m_s()
    if current is not None:
        world = replace(world, current_ned_m_s=current)
    if conditions.fluid is not None:
        world = replace(world, fluid=fluid_preset(conditions.fluid))
        config = replace(config, water=conditions.fluid)
    config = replace(config, world=world)
    vehicle = plan.vehicles[0] if plan.vehicles else None
    margins: dict[str, float | None] = {b: None for b in _BANDS}

    async def main(ls: lockstep.Lockstep) -> FlightSummary:
        if vehicle is not None:  # the labels stay what the plan declares (module docstring)
            for _, _, _, label_param, declared in _PACKS:
                result = ls.sitl.param_table.set(label_param, float(getattr(vehicle, declared)))
                if not result.accepted:
                    raise RuntimeError(f"{label_param}: {result.reason}")
        by_band: dict[str, list[tuple[float, dict[str, Any]]]] = {}
        for f in conditions.faults:
            fault = {k: v for k, v in f.items() if k not in ("band", "start_s")}
            by_band.setdefault(f["band"], []).append((f["start_s"], fault))
        for band, entries in by_band.items():
            ls.faults.schedule(band, entries)
        sampler = asyncio.ensure_future(_sample_margins(ls, margins))
        try:
            return await fly(ls.station, plan, sysid=config.sysid)
        finally:
            sampler.cancel()

    bound = max(600.0, 3.0 * _estimated_s(task.plan_path) + 600.0)
    base = _base_record(task, plan, conditions)
    try:
        summary = lockstep.run(main, config, tlog_dir=task.tlog_dir, max_sim_s=bound)
    except lockstep.LockstepTimeoutError as exc:  # the flight, not our code: a failure
        return replace(base, outcome="failure", reason=str(exc),
                       min_link_margin_db=dict(margins))
    return _from_summary(base, plan, conditions, summary, margins)


async def _sample_margins(ls: Lockstep, margins: dict[str, float | None]) -> None:
    """Once a second of simulated time: each band's margin from its channel's published
    link state (the worse direction), while its antenna is out of the water."""
    from link_models.budget import DIRECTIONS
    while True:
        for band in _BANDS:
            channel = ls.sitl.channels.get(band)
            if channel is None:
                continue
            state = channel.link_state()
            if state["geometry"]["in_water"]:
                continue
            worst = min(float(state[d]["margin_db"]) for d in DIRECTIONS)
            if math.isfinite(worst):
                low = margins[band]
                margins[band] = worst if low is None else min(low, worst)
        await asyncio.sleep(_MARGIN_PERIOD_S)


def _base_record(task: TrialTask, plan: Plan, conditions: Conditions) -> TrialRecord:
    return TrialRecord(plan=plan.metadata.name, campaign_seed=task.campaign_seed,
                       trial=task.trial, conditions=conditions.as_dict(),
                       faults=[dict(f) for f in conditions.faults], outcome="failure")


def _from_summary(base: TrialRecord, plan: Plan, conditions: Conditions,
                  summary: FlightSummary, margins: dict[str, float | None]) -> TrialRecord:
    phase_sim: list[float | None] = [None] * len(plan.phases)
    dark_periods = {b: 0 for b in _BANDS}
    dark_s = {b: 0.0 for b in _BANDS}
    failed_phase = failed_name = None
    for report in summary.phases:
        if 0 <= report.index < len(phase_sim):
            phase_sim[report.index] = None if report.sim_s is None else round(report.sim_s, 3)
        for d in report.dark:
            band = str(d.get("band"))
            dark_periods[band] = dark_periods.get(band, 0) + 1
            dark_s[band] = round(dark_s.get(band, 0.0) + float(d.get("duration_s") or 0.0), 3)
        if not report.ok and failed_phase is None and not summary.ok:
            failed_phase, failed_name = report.index, report.name
    used: dict[str, float] = {}
    margin: dict[str, float] = {}
    vehicle = plan.vehicles[0] if plan.vehicles else None
    for pack, battery_id, _, _, declared in _PACKS:
        b = summary.batteries.get(battery_id)
        if b is None or b.get("consumed_mah") is None:
            continue
        used[pack] = round(float(b["consumed_mah"]), 2)
        if vehicle is not None:
            factor = conditions.aerial_pack_factor if pack == "aerial" else \
                conditions.aquatic_pack_factor
            margin[pack] = round(_fitted_mah(float(getattr(vehicle, declared)), factor)
                                 - used[pack], 2)
    sim_s = round(sum(p for p in phase_sim if p is not None), 3) if any(
        p is not None for p in phase_sim) else None
    return replace(base, outcome="success" if summary.ok else "failure",
                   reason=None if summary.ok else summary.reason, failed_phase=failed_phase,
                   failed_phase_name=failed_name, sim_s=round(float(summary.time_s), 3)
                   if summary.time_s is not None else sim_s, phase_sim_s=phase_sim,
                   dark_periods=dark_periods, dark_s=dark_s, energy_used_mah=used,
                   energy_margin_mah=margin, min_link_margin_db=dict(margins))
