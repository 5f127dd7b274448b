"""The local engine: a pool of persistent worker processes on this machine, one trial each
at a time, a pipe per worker.

Why not ``concurrent.futures.ProcessPoolExecutor``: one dead worker breaks its whole pool
(every pending future fails). Here a worker that dies (killed, ``os._exit``, out of memory)
loses only the trial it held: the engine sees its process end without an answer, starts a
fresh worker and gives it that trial again (``attempt=2``); if that one dies too, the trial
gets an ``infrastructure`` record saying so. Workers are started with "spawn" (a fresh
interpreter, nothing inherited from a parent that may hold threads or a compiled kernel's
state), once, and live for the whole campaign, so the import cost is paid once per worker.

Each worker's numerical libraries run on one thread (``ONE_THREAD``): a worker is one
core's worth of work, and OpenBLAS's own threads, spinning between the small products a
flight makes, took a third of a core each from the worker beside it.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

from gcs.campaign.engine import RecordCallback
from gcs.campaign.errors import CampaignUsageError
from gcs.campaign.record import TrialRecord
from gcs.campaign.trial import TrialTask, infrastructure_record, run_trial

__all__ = ["LocalEngine", "default_workers"]

MAX_ATTEMPTS = 2
# In a worker's environment before it imports numpy (read once, when the library loads).
ONE_THREAD = {name: "1" for name in (
    "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _worker(conn: Connection) -> None:
    """A worker's life: take a task, answer its record, until told to stop (None) or the
    campaign's process is gone. Ctrl-C is the parent's to handle (it stops the pool): a
    worker ignores it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        record = run_trial(task)
        try:
            conn.send(record)
        except OSError:  # the campaign was killed while this trial flew: nobody to tell
            return


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """``values`` in ``os.environ`` for the block, where the user has not set them."""
    added = {k: v for k, v in values.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


@dataclass
class _Worker:
    process: BaseProcess
    conn: Connection
    task: TrialTask | None = None


class LocalEngine:
    """``LocalEngine(workers=K)``: K worker processes (default every core)."""

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise CampaignUsageError(f"--workers {workers}: must be at least 1")
        self.workers = workers or default_workers()
        self._ctx = multiprocessing.get_context("spawn")

    def _start(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(target=_worker, args=(child,), daemon=True,
                                    name="amphib-campaign-worker")
        with _environment(ONE_THREAD):
            process.start()  # a spawned child takes this process's environment as it is now
        child.close()
        return _Worker(process, parent)

    def run(self, tasks: Sequence[TrialTask], on_record: RecordCallback) -> None:
        pending: deque[TrialTask] = deque(tasks)
        if not pending:
            return
        pool = [self._start() for _ in range(min(self.workers, len(pending)))]
        try:
            for w in pool:
                self._give(w, pending)
            while any(w.task is not None for w in pool):
                busy = [w for w in pool if w.task is not None]
                ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
                for i, w in enumerate(pool):
                    if w.task is None or (w.conn not in ready and w.process.sentinel not in ready):
                        continue
                    record = self._answer(w)
                    if record is not None:
                        w.task = None
                        on_record(record)
                        self._give(w, pending)
                        continue
                    # The worker died holding its task: a fresh one, and the task again.
                    task = w.task
                    code = w.process.exitcode
                    w.task = None
                    w.conn.close()
                    w.process.join()
                    if task.attempt < MAX_ATTEMPTS:
                        pending.appendleft(replace(task, attempt=task.attempt + 1))
                    else:
                        on_record(infrastructure_record(
                            task, f"its worker died on each of {MAX_ATTEMPTS} attempts "
                            f"(last exit code {code})"))
                    if pending:  # a fresh worker only when there is a trial for it
                        pool[i] = self._start()
                        self._give(pool[i], pending)
        finally:
            for w in pool:
                self._stop(w)

    @staticmethod
    def _give(w: _Worker, pending: deque[TrialTask]) -> None:
        if pending:
            w.task = pending.popleft()
            w.conn.send(w.task)

    @staticmethod
    def _answer(w: _Worker) -> TrialRecord | None:
        """The worker's record, or None when it died without one."""
        try:
            if w.conn.poll():
                answer = w.conn.recv()
                if isinstance(answer, TrialRecord):
                    return answer
        except (EOFError, OSError):
            pass
        w.process.join(timeout=5.0)  # its sentinel fired: it has ended (or is ending)
        return None

    @staticmethod
    def _stop(w: _Worker) -> None:
        with contextlib.suppress(OSError, ValueError):
            w.conn.send(None)
        w.process.join(timeout=5.0)
        if w.process.is_alive():
            w.process.kill()
            w.process.join()
        w.conn.close()
