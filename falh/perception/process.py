"""Perception in a child process, for the memory thread.

A simulator (pybullet) holds the GIL while it renders and steps physics, so a perception thread
beside it gets no second core; a process does. The child builds its own PerceptionPipeline from
the same config and answers one frame at a time with the frame's features and each mask's world
point, i.e. what `MemoryThread.from_pipeline` computes in-process, bit for bit (same code, same
one torch thread). A child that fails or dies raises in the caller, with the child's traceback.
"""
from __future__ import annotations

import multiprocessing as mp
import traceback

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.geometry import mask_points_world


class PerceptionProcessError(RuntimeError):
    """The perception child failed or died; the message carries its traceback."""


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
            result = pipeline(frame)
            reply = ("ok", (result.features, mask_points_world(result.masks, frame.depth, frame.K, frame.T_world_cam)))
        except BaseException:  # noqa: BLE001 - reported to the parent, which raises it
            conn.send(("error", traceback.format_exc()))
            return
        conn.send(reply)


class PerceptionProcess:
    """A `Perceive` callable (frame -> (features, world points)) backed by a child process."""

    def __init__(self, config: PerceptionConfig, start_timeout_s: float = 300.0) -> None:
        ctx = mp.get_context("spawn")  # no fork of a parent holding a simulator and torch threads
        self._conn, child_conn = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(child_conn, config), name="falh-perception", daemon=True)
        self._process.start()
        child_conn.close()
        self._closed = False
        if not self._conn.poll(start_timeout_s):
            self.close()
            raise PerceptionProcessError(f"perception process did not start within {start_timeout_s} s")
        status, payload = self._receive()
        if status != "ready":
            raise PerceptionProcessError(f"perception process sent {status!r} before it was ready")

    def _exited(self, exc: BaseException) -> PerceptionProcessError:
        self._closed = True
        self._process.join(timeout=5.0)
        return PerceptionProcessError(f"perception process exited (code {self._process.exitcode}) without an answer "
                                      f"({type(exc).__name__})")

    def _receive(self):
        try:
            status, payload = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise self._exited(exc) from exc
        if status == "error":
            self._closed = True
            self._process.join(timeout=5.0)
            raise PerceptionProcessError(f"perception process failed:\n{payload}")
        return status, payload

    def __call__(self, frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray]:
        if self._closed:
            raise FalhError("perception process is closed")
        try:
            self._conn.send(frame)
        except OSError as exc:  # BrokenPipeError: the child is gone
            raise self._exited(exc) from exc
        _, (features, points) = self._receive()
        return features, points

    def close(self) -> None:
        if not self._closed and self._process.is_alive():
            self._conn.send(None)
        self._closed = True
        self._process.join(timeout=10.0)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self._conn.close()

    def __enter__(self) -> "PerceptionProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
