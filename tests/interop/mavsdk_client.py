"""What the MAVSDK-Python 4.x client scripts share: connect as a ground station, wait on a
telemetry stream or a polled call (in wall time: these are clients), and run as a script that
prints the step that failed. The scripts run as their own processes (MAVSDK owns threads and
an event loop), so this sits beside them and they import it by name."""

from __future__ import annotations

import asyncio
import sys
from collections.abc import AsyncIterator, Awaitable, Callable, Coroutine
from contextlib import asynccontextmanager
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk


async def first(gen, cond: Callable[[Any], bool], timeout: float):
    """The first value of the stream ``gen`` for which ``cond`` holds, within ``timeout`` s."""
    async def scan():
        async for value in gen:
            if cond(value):
                return value
        return None
    return await asyncio.wait_for(scan(), timeout)


async def until(check: Callable[[], Awaitable[bool]], timeout: float, what: str) -> None:
    """Poll an async predicate until it holds; TimeoutError naming ``what`` after ``timeout``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not await check():
        if loop.time() > deadline:
            raise TimeoutError(f"never {what}")
        await asyncio.sleep(0.2)


@asynccontextmanager
async def autopilot(url: str) -> AsyncIterator[Any]:
    """MAVSDK as a ground station on ``url``, and the first autopilot it finds (30 s)."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(30.0)
        if system is None:
            raise RuntimeError("no autopilot within 30 s")
        yield system


def run_script(flight: Coroutine[Any, Any, None]) -> int:
    """Run ``flight``; 0 if every step succeeded, else 1 with the failed step on stderr."""
    try:
        asyncio.run(flight)
    except Exception as exc:  # report the step that failed, as a script does
        print(f"failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0
