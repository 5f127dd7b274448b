"""The ``ray`` engine: a campaign's trials as Ray tasks on a Ray cluster (the ``cluster`` extra).

``RayEngine(address, workers).run(tasks, on_record)`` runs at most ``workers`` trials at
once (default: every CPU of the cluster), each one Ray task running
``gcs.campaign.trial.run_trial``, and calls ``on_record`` as each finishes (``ray.wait``).
When the workers are all the cluster's CPUs, twice that many are submitted, so a worker
that finishes a trial starts the next one queued beside it at once rather than after a
round trip to the driver.

- ``address``: ``"auto"`` (default) is the cluster that ``ray start`` started on this
  machine (or ``RAY_ADDRESS``); ``"HOST:PORT"`` a head's address; ``None`` (the command
  line without ``--address``) is that same cluster when one answers, else a Ray of the
  engine's own on this machine for this run, on 127.0.0.1 only, stopped after.
- A worker that dies (killed, ``os._exit``, out of memory, its node lost) loses only its
  trial, which is submitted again with ``attempt=2``; a second death gives the trial an
  ``infrastructure`` record. The retry is ours (``max_retries=0``), not Ray's: Ray does not
  tell a task which attempt it is, and the record must say so.
- Workers must import this project: on one machine the engine passes the driver's project
  directory on ``PYTHONPATH`` (``runtime_env``); on a real cluster install the project on
  every node, or give a ``runtime_env`` (``working_dir``/``py_modules``), e.g. by running
  the campaign as a Ray job (docs/campaigns.md, "On a cluster"). The plan file travels with
  the tasks, so a node without it still flies the same plan.
- One machine, loopback only: Ray turns 127.0.0.1 into the machine's outward address (and
  its servers then listen on every interface) unless ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``
  is in the environment before ray is imported; the engine sets it for a loopback address
  or ``address=None``. Usage statistics are off (``RAY_USAGE_STATS_ENABLED=0``).
"""

from __future__ import annotations

import contextlib
import hashlib
import ipaddress
import logging
import os
import socket
import sys
import tempfile
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from gcs.campaign.engine import RecordCallback
from gcs.campaign.errors import CampaignError, CampaignUsageError
from gcs.campaign.record import TrialRecord
from gcs.campaign.trial import TrialTask, infrastructure_record, run_trial

__all__ = ["MAX_ATTEMPTS", "RAY_MISSING", "RayEngine", "is_loopback_address"]

MAX_ATTEMPTS = 2
RAY_MISSING = "the ray engine needs Ray: install the cluster extra: pip install -e '.[cluster]'"
#: Ray keeps a one-machine cluster on 127.0.0.1 only with this set to 0 (module docstring).
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
_PROBE_TIMEOUT_S = 3.0
# The project's root: the directory holding the ``gcs`` package (the workers' PYTHONPATH on
# a cluster on this machine).
_PROJECT_ROOT = str(Path(__file__).resolve().parents[2])


def is_loopback_address(address: str) -> bool:
    """Whether ``HOST:PORT`` names this machine's loopback (127.0.0.0/8, ::1, localhost)."""
    host = _split(address)[0]
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _split(address: str) -> tuple[str, int | None]:
    host, sep, port = address.rpartition(":")
    if not sep:
        return address, None
    host = host.strip("[]")
    return host, int(port) if port.isdigit() else None


def _auto_address() -> str | None:
    """The address ``"auto"`` means, when it can be told without connecting: RAY_ADDRESS,
    else the one ``ray start`` noted in its temp directory (Ray's own convention)."""
    env = os.environ.get("RAY_ADDRESS")
    if env and env != "auto":
        return env
    note = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    with contextlib.suppress(OSError):
        return note.read_text().strip() or None
    return None


def _answers(address: str | None) -> bool:
    """Whether something accepts a TCP connection at ``HOST:PORT`` (quickly)."""
    if not address or address.startswith("ray://"):
        return False
    host, port = _split(address)
    if port is None:
        return False
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return True
    except OSError:
        return False


def _remote_trial(task: TrialTask, plan_text: bytes) -> TrialRecord:
    """What a Ray worker runs: the plan written where this node can read it when the
    driver's path is not there (another machine), then the trial."""
    if not os.path.exists(task.plan_path):
        digest = hashlib.sha256(plan_text).hexdigest()[:16]
        local = Path(tempfile.gettempdir()) / "amphib-campaign-plans" / digest / Path(
            task.plan_path).name
        if not local.exists():
            local.parent.mkdir(parents=True, exist_ok=True)
            tmp = local.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(plan_text)
            tmp.replace(local)
        task = replace(task, plan_path=str(local))
    return run_trial(task)


class RayEngine:
    """Run trials as Ray tasks (module docstring). ``runtime_env`` is passed to
    ``ray.init`` (merged over the engine's own ``PYTHONPATH`` on this machine)."""

    def __init__(self, address: str | None = "auto", workers: int | None = None,
                 runtime_env: Mapping[str, Any] | None = None) -> None:
        if workers is not None and workers < 1:
            raise CampaignUsageError(f"--workers {workers}: must be at least 1")
        if address is None and _answers(_auto_address()):
            address = "auto"  # a cluster runs here: use it rather than start another
        self.address = address
        self.workers = workers
        self.runtime_env = dict(runtime_env or {})
        target = _auto_address() if address == "auto" else address
        # None: our own Ray; a loopback address: a head on this machine (docstring).
        self._loopback = target is None or is_loopback_address(target)
        self._ray = self._import_ray()
        if address not in (None, "auto") and not address.startswith("ray://"):
            self._probe(address)

    def _import_ray(self) -> Any:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        if self._loopback:
            if "ray" in sys.modules and os.environ.get(LOOPBACK_ENV) != "0":
                logging.getLogger(__name__).warning(
                    "ray was imported before %s=0 was set: Ray may use this machine's "
                    "outward address", LOOPBACK_ENV)
            os.environ[LOOPBACK_ENV] = "0"
        try:
            import ray
        except ImportError:
            raise CampaignUsageError(RAY_MISSING) from None
        return ray

    @staticmethod
    def _probe(address: str) -> None:
        """A Ray client given a wrong address retries for minutes: a plain TCP connect to
        the head's port first, so a wrong ``--address`` is one line at once."""
        host, port = _split(address)
        if port is None:
            raise CampaignUsageError(f"--address {address}: give HOST:PORT (the head's port, "
                                     "6379 unless ray start --port said otherwise) or auto")
        try:
            with socket.create_connection((host, port), timeout=_PROBE_TIMEOUT_S):
                pass
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise CampaignError(f"cannot reach the Ray cluster at {address}: {reason} (is "
                                "ray start --head running there?)") from None

    def _runtime_env(self) -> dict[str, Any]:
        env = dict(self.runtime_env)
        if self._loopback and "working_dir" not in env and "py_modules" not in env:
            # A cluster on this machine: its workers import the project from where we do.
            env_vars = dict(env.get("env_vars") or {})
            path = [p for p in (_PROJECT_ROOT, env_vars.get("PYTHONPATH")) if p]
            env_vars["PYTHONPATH"] = os.pathsep.join(path)
            env["env_vars"] = env_vars
        return env

    def _connect(self) -> bool:
        """``ray.init``; whether we did (and so shut it down after)."""
        ray = self._ray
        if ray.is_initialized():
            return False
        kwargs: dict[str, Any] = {"runtime_env": self._runtime_env(), "log_to_driver": False,
                                  "logging_level": logging.WARNING}
        if self.address is None:
            kwargs.update(address="local", include_dashboard=False,
                          _node_ip_address="127.0.0.1")
            if self.workers is not None:
                kwargs["num_cpus"] = self.workers
        else:
            kwargs["address"] = self.address
        try:
            ray.init(**kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise CampaignError(f"cannot connect to the Ray cluster at {self.address}: "
                                f"{_first_line(exc)}") from None
        return True

    def _in_flight(self) -> int:
        """How many tasks to keep submitted. When the workers are the cluster's every CPU,
        twice that: each task takes one CPU, so Ray runs ``workers`` of them and queues the
        rest beside them. Fewer workers than CPUs: exactly that many, or Ray would run more."""
        cpus = max(1, int(self._ray.cluster_resources().get("CPU", 1)))
        if self.workers is not None and self.workers < cpus:
            return self.workers
        return 2 * cpus

    def run(self, tasks: Sequence[TrialTask], on_record: RecordCallback) -> None:
        if not tasks:
            return
        ray = self._ray
        started = self._connect()
        inflight: dict[Any, TrialTask] = {}
        try:
            remote = ray.remote(max_retries=0, retry_exceptions=False, num_cpus=1)(
                _remote_trial)
            plans = {p: ray.put(Path(p).read_bytes()) for p in {t.plan_path for t in tasks}}
            limit = self._in_flight()
            pending: deque[TrialTask] = deque(tasks)
            while pending or inflight:
                # Bounded: a campaign of 10,000 trials is not 10,000 tasks in Ray at once.
                while pending and len(inflight) < limit:
                    task = pending.popleft()
                    ref = remote.options(name=f"trial-{task.trial}").remote(
                        task, plans[task.plan_path])
                    inflight[ref] = task
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    task = inflight.pop(ref)
                    record = self._outcome(ref, task, pending)
                    if record is not None:
                        on_record(record)
        finally:
            for ref in inflight:  # interrupted: nothing left running for us
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            if started:
                ray.shutdown()

    def _outcome(self, ref: Any, task: TrialTask, pending: deque[TrialTask]
                 ) -> TrialRecord | None:
        """The task's record; None when it was queued again (its worker died once)."""
        ex = self._ray.exceptions
        try:
            record: TrialRecord = self._ray.get(ref)
        except (ex.WorkerCrashedError, ex.NodeDiedError, ex.OutOfMemoryError,
                ex.ObjectLostError) as exc:
            if task.attempt < MAX_ATTEMPTS:
                pending.appendleft(replace(task, attempt=task.attempt + 1))
                return None
            return infrastructure_record(task, f"its Ray worker died on each of "
                                         f"{MAX_ATTEMPTS} attempts ({type(exc).__name__})")
        except ex.RuntimeEnvSetupError as exc:
            raise CampaignError(f"Ray could not set up the workers' runtime_env: "
                                f"{_first_line(exc)}") from None
        except ex.RayTaskError as exc:
            cause = exc.cause if isinstance(getattr(exc, "cause", None), BaseException) else exc
            # A worker without the project: Ray says "failed to import" (its RuntimeError)
            # or the ImportError itself. Every task would fail alike: stop, one line.
            if isinstance(cause, ImportError) or "failed to import" in str(cause):
                raise CampaignError("the Ray workers cannot import this project: install it "
                                    "on every node or give a runtime_env (docs/campaigns.md, "
                                    "On a cluster)") from None
            # run_trial never raises: this is the task's own machinery failing.
            return infrastructure_record(task, f"Ray task failed: {type(cause).__name__}: "
                                         f"{_first_line(cause)}")
        except ex.RayError as exc:
            return infrastructure_record(task, f"Ray: {type(exc).__name__}: "
                                         f"{_first_line(exc)}")
        if record.attempt != task.attempt:
            record = replace(record, attempt=task.attempt)
        return record


def _first_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__
