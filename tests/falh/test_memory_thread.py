"""The memory thread with real threads: consistent snapshots, drop counting, failure surfacing."""
from dataclasses import replace
import threading
import time

import numpy as np
import pytest

from falh.config import TEST_DOUBLES_PERCEPTION, MemoryConfig
from falh.errors import FalhError
from falh.geometry import Pose2D, camera_pose_from_ground
from falh.memory import Memory
from falh.memory_thread import MemoryThread, MemoryThreadError
from falh.perception import PerceptionPipeline
from tests.falh.scene import two_objects, unit, view

DIM = 8


def features_for_stamp(i):
    """Feature set determined by the stamp, so a reader can check each entry is whole."""
    return np.stack([unit(DIM, (i % DIM, 1.0))] * (i % 3 + 1))


def stamped_features(frame):
    return features_for_stamp(int(frame.stamp))


def frames(n):
    # 5 cells x 2 headings, visited over and over: plenty of overwrites
    return [view(pose=Pose2D(0.6 * (i % 5), 0.0, np.pi * (i % 2)), stamp=float(i), size=(8, 6)) for i in range(n)]


def test_queries_during_ingestion_see_consistent_snapshots():
    memory = Memory(MemoryConfig(queue_size=4), DIM)
    problems, versions, stop = [], set(), threading.Event()

    def reader():
        last_version = -1
        while not stop.is_set():
            snap = thread.snapshot()
            if snap.version < last_version:
                problems.append("version went backwards")
            last_version = snap.version
            versions.add(snap.version)
            rows = 0
            for entry in snap.entries:
                i = int(entry.stamp)
                expected = features_for_stamp(i)
                if entry.features.shape != expected.shape or not np.allclose(entry.features, expected, atol=1e-3):
                    problems.append(f"entry {entry.key} torn at stamp {i}")
                rows += len(entry.features)
            if rows != snap.feature_rows:
                problems.append("matrix rows disagree with entries")
            if len(snap.entries):
                scores = snap.scores(unit(DIM, (0, 1.0)))
                best = [np.max(e.features.astype(np.float32) @ unit(DIM, (0, 1.0))) for e in snap.entries]
                if not np.allclose(scores, best, atol=1e-3):
                    problems.append("scores disagree with entries")

    def slowish(frame):
        time.sleep(0.0005)  # ingestion long enough for readers to interleave with writes
        return stamped_features(frame)

    thread = MemoryThread(memory, slowish)
    readers = [threading.Thread(target=reader) for _ in range(2)]
    for r in readers:
        r.start()
    for frame in frames(400):
        thread.submit(frame)
        time.sleep(0.0005)  # a camera's pace, not a burst
    thread.flush()
    stop.set()
    for r in readers:
        r.join()
    thread.close()
    assert problems == []
    stats = thread.stats
    assert stats.submitted == 400 and stats.processed + stats.dropped == 400 and stats.pending == 0
    assert 1 <= len(memory) <= 10 and stats.processed >= 1
    assert len(versions) > 5  # the readers really queried while the thread was writing


def test_threaded_without_drops_equals_synchronous_mode():
    results = []
    for synchronous in (False, True):
        memory = Memory(MemoryConfig(), DIM)
        with MemoryThread(memory, stamped_features, queue_size=1000, synchronous=synchronous) as thread:
            for frame in frames(60):
                thread.submit(frame)
            thread.flush()
            assert thread.stats.dropped == 0
        results.append({e.key: (e.stamp, e.features.tobytes()) for e in memory.snapshot().entries})
    assert results[0] == results[1]


def test_stale_frames_are_dropped_and_counted():
    gate, started = threading.Event(), threading.Event()

    def slow(frame):
        started.set()
        gate.wait(10)
        return stamped_features(frame)

    thread = MemoryThread(Memory(MemoryConfig(queue_size=1), DIM), slow)
    batch = frames(5)
    thread.submit(batch[0])
    assert started.wait(10)
    for frame in batch[1:]:
        thread.submit(frame)  # only the newest waits; 3 are dropped
    gate.set()
    thread.flush()
    thread.close()
    stats = thread.stats
    assert (stats.processed, stats.dropped) == (2, 3)
    assert max(e.stamp for e in thread.memory.snapshot().entries) == 4.0


def test_exception_in_the_thread_reaches_the_owner():
    def fails_on_third(frame):
        if frame.stamp == 2.0:
            raise ValueError("encoder exploded")
        return stamped_features(frame)

    thread = MemoryThread(Memory(MemoryConfig(queue_size=100), DIM), fails_on_third)
    for frame in frames(5):
        thread.submit(frame)
    with pytest.raises(MemoryThreadError, match="stamped 2.0: ValueError: encoder exploded") as info:
        thread.flush()
    assert isinstance(info.value.__cause__, ValueError)
    for call in (lambda: thread.submit(frames(1)[0]), thread.snapshot, thread.close):
        with pytest.raises(MemoryThreadError):
            call()


def test_bad_backend_output_and_bad_input_raise_to_the_caller():
    thread = MemoryThread(Memory(MemoryConfig(), DIM), lambda f: np.ones((2, DIM), np.float32), synchronous=True)
    with pytest.raises(MemoryThreadError) as info:
        thread.submit(frames(1)[0])
    assert isinstance(info.value.__cause__, FalhError)
    ok = MemoryThread(Memory(MemoryConfig(), DIM), stamped_features, synchronous=True)
    with pytest.raises(FalhError, match="RGBDFrame"):
        ok.submit("not a frame")
    looking_down = view(pose=Pose2D(0, 0, 0), size=(8, 6))
    down = type(looking_down)(looking_down.rgb, looking_down.depth, looking_down.K,
                              camera_pose_from_ground(Pose2D(0, 0, 0), 1.0, pitch=np.pi / 2), 0.0)
    with pytest.raises(FalhError, match="vertical"):
        ok.submit(down)
    ok.submit(frames(1)[0])  # the thread is still healthy
    ok.close()
    with pytest.raises(FalhError, match="closed"):
        ok.submit(frames(1)[0])


def test_pipeline_feeds_the_thread():
    pipeline = PerceptionPipeline.from_config(replace(TEST_DOUBLES_PERCEPTION, feature_dim=32))
    memory = Memory(MemoryConfig(), 32)
    with MemoryThread.from_pipeline(memory, pipeline, synchronous=True) as thread:
        thread.submit(two_objects())
    (entry,) = memory.snapshot().entries
    assert entry.features.shape == (3, 32)
    # each mask's world point comes from the frame's depth: the red and blue rectangles stand
    # 2 m and 3 m ahead of a camera at the origin looking along +x, the background 4 m
    assert sorted(entry.points[:, 0].tolist()) == pytest.approx([2.0, 3.0, 4.0], abs=1e-3)


def test_ordered_reads_see_every_frame_submitted_before_them():
    """Ordered mode runs beside the caller but never drops, and each snapshot waits for the
    backlog: the same memory as synchronous mode at every read."""
    release = threading.Event()

    def held(frame):
        release.wait(10)
        return stamped_features(frame)

    thread = MemoryThread(Memory(MemoryConfig(queue_size=1), DIM), held, ordered=True)
    batch = frames(12)
    for frame in batch:
        thread.submit(frame)  # queue_size 1, yet nothing is dropped
    assert thread.stats.processed == 0  # submit did not wait for perception
    threading.Timer(0.2, release.set).start()
    seen = thread.snapshot()
    assert thread.stats.dropped == 0 and thread.stats.processed == 12
    memory = Memory(MemoryConfig(), DIM)
    with MemoryThread(memory, stamped_features, synchronous=True) as reference:
        for frame in batch:
            reference.submit(frame)
    expected = {e.key: (e.stamp, e.features.tobytes()) for e in memory.snapshot().entries}
    assert {e.key: (e.stamp, e.features.tobytes()) for e in seen.entries} == expected
    release.clear()
    threading.Timer(0.2, release.set).start()
    thread.submit(frames(13)[-1])  # held in the thread until the timer fires
    with MemoryThread(memory, stamped_features, synchronous=True) as reference:
        reference.submit(frames(13)[-1])
    assert thread.memory_bytes == memory.nbytes  # the read waited for the 13th frame
    thread.close()
    with pytest.raises(FalhError, match="exclude"):
        MemoryThread(Memory(MemoryConfig(), DIM), stamped_features, synchronous=True, ordered=True)
