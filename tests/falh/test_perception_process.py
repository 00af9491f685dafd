"""Perception in a child process: the same features and points as in-process, failures raised."""
from dataclasses import replace

import numpy as np
import pytest

from falh.config import TEST_DOUBLES_PERCEPTION, MemoryConfig
from falh.memory import Memory
from falh.memory_thread import MemoryThread, MemoryThreadError
from falh.perception import PerceptionPipeline
from falh.perception.process import PerceptionProcess, PerceptionProcessError
from tests.falh.scene import two_objects

CONFIG = replace(TEST_DOUBLES_PERCEPTION, feature_dim=32)


def test_child_process_perceives_as_the_pipeline_does():
    frame = two_objects()
    memory_in, memory_out = Memory(MemoryConfig(), 32), Memory(MemoryConfig(), 32)
    with MemoryThread.from_pipeline(memory_in, PerceptionPipeline.from_config(CONFIG), synchronous=True) as thread:
        thread.submit(frame)
    with PerceptionProcess(CONFIG) as perceive, MemoryThread(memory_out, perceive, ordered=True) as thread:
        thread.submit(frame)
        (entry,) = thread.snapshot().entries
    (expected,) = memory_in.snapshot().entries
    assert entry.features.tobytes() == expected.features.tobytes()
    assert np.array_equal(entry.points, expected.points)


def test_a_failing_child_reaches_the_memory_threads_owner():
    broken = replace(CONFIG, image_encoder="no-such-encoder")
    with pytest.raises(PerceptionProcessError, match="no-such-encoder"):
        PerceptionProcess(broken)
    perceive = PerceptionProcess(CONFIG)
    perceive._process.kill()  # the child dies mid-run
    perceive._process.join()
    thread = MemoryThread(Memory(MemoryConfig(), 32), perceive, ordered=True)
    thread.submit(two_objects())
    with pytest.raises(MemoryThreadError, match="perception process exited"):
        thread.snapshot()
    perceive.close()
