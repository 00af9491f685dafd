"""The dedicated perception thread (paper III-A: "perception updates run continuously").

Frames arrive through a bounded latest-frame queue: when it is full the oldest frame is dropped
and counted, since a stale view is worth less than the newest one. Readers query immutable
snapshots, so a query never sees a half-written entry. A failure inside the thread is kept and
raised to the owner on its next call (submit / snapshot / flush / close); the thread never dies
silently. `synchronous=True` processes every frame in order inside submit(), for tests and
reproducible runs. `ordered=True` is as reproducible and still runs beside the caller: no frame
is dropped, and snapshot() first waits for every frame submitted before it, so each read sees
what synchronous mode would have (with a perceiver in another process, `PerceptionProcess`, the
perception then uses a second core).
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.geometry import mask_points_world
from falh.memory import Memory, MemorySnapshot

# A frame's features, or (features, their (n, 3) world points) when the perceiver knows them.
Perceive = Callable[[RGBDFrame], "np.ndarray | tuple[np.ndarray, np.ndarray]"]


def perceive_with(pipeline, frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray]:
    """A PerceptionPipeline's features for the frame (equation 2's F_t) and each mask's world
    point from the frame's depth: what the memory stores, in this process or a perception child."""
    result = pipeline(frame)
    return result.features, mask_points_world(result.masks, frame.depth, frame.K, frame.T_world_cam)


class MemoryThreadError(RuntimeError):
    """The memory thread stopped on an exception; the original is the __cause__. A RuntimeError,
    not a FalhError: frames are validated before queueing, so this is a backend failure or a bug."""


@dataclass(frozen=True)
class ThreadStats:
    submitted: int
    processed: int
    dropped: int
    pending: int
    busy_s: float

    @property
    def ingest_hz(self) -> float:
        return self.processed / self.busy_s if self.busy_s > 0 else 0.0


class MemoryThread:
    def __init__(self, memory: Memory, perceive: Perceive, queue_size: int | None = None, synchronous: bool = False,
                 ordered: bool = False, flush_timeout_s: float = 300.0) -> None:
        self.memory = memory
        self._perceive = perceive
        self._queue_size = memory.config.queue_size if queue_size is None else queue_size
        if self._queue_size < 1:
            raise FalhError(f"queue_size must be >= 1, got {self._queue_size}")
        if synchronous and ordered:
            raise FalhError("MemoryThread: synchronous and ordered exclude each other (ordered runs a thread)")
        self.synchronous = synchronous
        self.ordered = ordered
        # How long flush() (and an ordered snapshot()) waits for the backlog before it calls the
        # thread stuck: a busy 2-core machine takes ~0.3 s a frame.
        self.flush_timeout_s = flush_timeout_s
        self._queue: deque[RGBDFrame] = deque()
        self._cond = threading.Condition()
        self._error: BaseException | None = None
        self._error_stamp: float | None = None
        self._closed = False
        self._busy = False
        self._submitted = self._processed = self._dropped = 0
        self._busy_s = 0.0
        self._thread: threading.Thread | None = None
        if not synchronous:
            self._thread = threading.Thread(target=self._run, name="falh-memory", daemon=True)
            self._thread.start()

    @classmethod
    def from_pipeline(cls, memory: Memory, pipeline, **kwargs) -> "MemoryThread":
        """Feed the memory with a PerceptionPipeline's output (`perceive_with`), in this process."""
        return cls(memory, lambda frame: perceive_with(pipeline, frame), **kwargs)

    # ---- owner side --------------------------------------------------------------------
    def _raise_if_failed(self) -> None:
        if self._error is not None:
            err = self._error
            raise MemoryThreadError(
                f"memory thread failed on the frame stamped {self._error_stamp}: {type(err).__name__}: {err}"
            ) from err

    def submit(self, frame: RGBDFrame) -> None:
        if not isinstance(frame, RGBDFrame):
            raise FalhError(f"submit: expected an RGBDFrame, got {type(frame).__name__}")
        # A frame the memory cannot key (camera looking straight up/down) is refused here, in the
        # owner's thread, so one odd frame cannot stop the mapping thread.
        self.memory.locate(frame.T_world_cam)
        with self._cond:
            self._raise_if_failed()
            if self._closed:
                raise FalhError("submit: the memory thread is closed")
            self._submitted += 1
            if self.synchronous:
                self._process(frame)
                self._raise_if_failed()
                return
            if len(self._queue) >= self._queue_size and not self.ordered:
                self._queue.popleft()
                self._dropped += 1
            self._queue.append(frame)
            self._cond.notify_all()

    def snapshot(self) -> MemorySnapshot:
        """A consistent view for queries; raises first if the thread has failed. Ordered: the view
        after every frame submitted so far."""
        if self.ordered:
            self.flush()
        with self._cond:
            self._raise_if_failed()
        return self.memory.snapshot()

    @property
    def memory_bytes(self) -> int:
        """The memory's resident bytes as a reader sees them (ordered: after every frame submitted)."""
        if self.ordered:
            self.flush()
        return self.memory.nbytes

    def flush(self, timeout_s: float | None = None) -> None:
        """Wait until every queued frame is processed (or the thread fails)."""
        timeout_s = self.flush_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while (self._queue or self._busy) and self._error is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"memory thread still busy after {timeout_s} s")
                self._cond.wait(remaining)
            self._raise_if_failed()

    def close(self) -> None:
        """Stop the thread (pending frames are discarded) and surface any failure."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._cond:
            self._raise_if_failed()

    def restart_after_fork(self) -> None:
        """In a forked copy of the owner: fork copies no thread, so start a fresh one on the same
        memory (and a fresh lock: the old one's waiters are gone). Call it after flush(), so that no
        frame was in flight when the process forked."""
        if self._queue or self._busy:
            raise FalhError("restart_after_fork: frames were still queued when the process forked; flush() first")
        self._cond = threading.Condition()
        if not self.synchronous and not self._closed:
            self._thread = threading.Thread(target=self._run, name="falh-memory", daemon=True)
            self._thread.start()

    def __enter__(self) -> "MemoryThread":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:  # do not mask the owner's own exception with the thread's
            with self._cond:
                self._closed = True
                self._cond.notify_all()
            if self._thread is not None:
                self._thread.join()

    @property
    def stats(self) -> ThreadStats:
        with self._cond:
            return ThreadStats(self._submitted, self._processed, self._dropped, len(self._queue), self._busy_s)

    # ---- thread side -------------------------------------------------------------------
    def _process(self, frame: RGBDFrame) -> None:
        """Called with self._cond held in synchronous mode, released in threaded mode."""
        start = time.perf_counter()
        try:
            perceived = self._perceive(frame)
            features, points = perceived if isinstance(perceived, tuple) else (perceived, None)
            self.memory.insert(features, frame.T_world_cam, frame.stamp, points, frame.depth, frame.K)
        except BaseException as exc:  # noqa: BLE001 - stored and re-raised to the owner
            self._error, self._error_stamp = exc, frame.stamp
            return
        finally:
            self._busy_s += time.perf_counter() - start
        self._processed += 1

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait()
                if self._closed:
                    self._queue.clear()
                    self._cond.notify_all()
                    return
                frame = self._queue.popleft()
                self._busy = True
            try:
                self._process(frame)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
                    if self._error is not None:
                        self._queue.clear()
                        return
