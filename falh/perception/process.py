"""Perception in child processes, for the memory thread and the perception benchmark.

A simulator (pybullet) holds the GIL while it renders and steps physics, so a perception thread
beside it gets no second core; a process does. Each child builds its own PerceptionPipeline from
the same config and answers one frame at a time with the frame's features and each mask's world
point (`perceive_with`, what `MemoryThread.from_pipeline` computes in-process), bit for bit (same code, same
one torch thread). With several children, frames go to them in turn and results come back in
the order the frames were submitted. A child that fails or dies raises in the caller, with the
child's traceback.
"""
from __future__ import annotations

import multiprocessing as mp
import traceback
from collections import deque

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.memory_thread import perceive_with


class PerceptionProcessError(RuntimeError):
    """A perception child failed or died; the message carries its traceback."""


def _serve(conn, config: PerceptionConfig) -> None:
    try:
        from falh.perception.pipeline import PerceptionPipeline

        pipeline = PerceptionPipeline.from_config(config)
    except BaseException:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", traceback.format_exc()))
        return
    conn.send(("ready", None))
    while True:
        frame = conn.recv()
        if frame is None:
            return
        try:
            reply = ("ok", perceive_with(pipeline, frame))
        except BaseException:  # noqa: BLE001 - reported to the parent, which raises it
            conn.send(("error", traceback.format_exc()))
            return
        conn.send(reply)


class PerceptionProcess:
    """A `Perceive` callable (frame -> (features, world points)) backed by `workers` child
    processes; submit() / result() keep several frames in flight."""

    def __init__(self, config: PerceptionConfig, workers: int = 1, start_timeout_s: float = 300.0) -> None:
        if workers < 1:
            raise FalhError(f"PerceptionProcess: workers must be >= 1, got {workers}")
        ctx = mp.get_context("spawn")  # no fork of a parent holding a simulator and torch threads
        self._children: list[tuple[object, object]] = []  # (connection, process)
        self._in_flight: deque[int] = deque()  # child index of each submitted frame, in order
        self._next = 0
        self._closed = False
        for i in range(workers):
            conn, child_conn = ctx.Pipe()
            process = ctx.Process(target=_serve, args=(child_conn, config), name=f"falh-perception-{i}", daemon=True)
            process.start()
            child_conn.close()
            self._children.append((conn, process))
        for i, (conn, _) in enumerate(self._children):
            if not conn.poll(start_timeout_s):
                self.close()
                raise PerceptionProcessError(f"perception process {i} did not start within {start_timeout_s} s")
            status, _ = self._receive(i)
            if status != "ready":
                self.close()
                raise PerceptionProcessError(f"perception process {i} sent {status!r} before it was ready")

    @property
    def workers(self) -> int:
        return len(self._children)

    @property
    def in_flight(self) -> int:
        return len(self._in_flight)

    def _exited(self, i: int, exc: BaseException) -> PerceptionProcessError:
        process = self._children[i][1]
        process.join(timeout=5.0)
        self.close()
        return PerceptionProcessError(f"perception process {i} exited (code {process.exitcode}) without an answer "
                                      f"({type(exc).__name__})")

    def _receive(self, i: int):
        try:
            status, payload = self._children[i][0].recv()
        except (EOFError, OSError) as exc:
            raise self._exited(i, exc) from exc
        if status == "error":
            self.close()
            raise PerceptionProcessError(f"perception process {i} failed:\n{payload}")
        return status, payload

    def submit(self, frame: RGBDFrame) -> None:
        if self._closed:
            raise FalhError("perception process is closed")
        i = self._next
        try:
            self._children[i][0].send(frame)
        except OSError as exc:  # BrokenPipeError: the child is gone
            raise self._exited(i, exc) from exc
        self._in_flight.append(i)
        self._next = (i + 1) % len(self._children)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """The (features, world points) of the oldest frame submitted and not yet returned."""
        if not self._in_flight:
            raise FalhError("PerceptionProcess.result: no frame in flight")
        _, (features, points) = self._receive(self._in_flight.popleft())
        return features, points

    def __call__(self, frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray]:
        if self._in_flight:
            raise FalhError("PerceptionProcess: frames still in flight; collect them with result() first")
        self.submit(frame)
        return self.result()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            for conn, process in self._children:
                if process.is_alive():
                    conn.send(None)
        for conn, process in self._children:
            process.join(timeout=10.0)
            if process.is_alive():
                process.kill()
                process.join()
            conn.close()

    def __enter__(self) -> "PerceptionProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
