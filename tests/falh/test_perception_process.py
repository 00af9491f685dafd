"""Perception in a child process: the same features and points as in-process, failures raised."""
from dataclasses import replace

import numpy as np
import pytest

from falh.config import TEST_DOUBLES_PERCEPTION, MemoryConfig
from falh.errors import FalhError
from falh.memory import Memory
from falh.memory_thread import MemoryThread, MemoryThreadError
from falh.perception import PerceptionPipeline
from falh.perception.process import PerceptionProcess, PerceptionProcessError
from tests.falh.scene import two_objects, view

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
    child = perceive._children[0][1]
    child.kill()  # the child dies mid-run
    child.join()
    thread = MemoryThread(Memory(MemoryConfig(), 32), perceive, ordered=True)
    thread.submit(two_objects())
    with pytest.raises(MemoryThreadError, match=r"perception process 0 exited \(code -9\)"):
        thread.snapshot()
    perceive.close()


def test_several_children_return_results_in_submission_order():
    """Frames go to the children in turn; results come back in the order they were submitted."""
    scenes = [view([("red", 5 + 8 * i, 10, 20 + 8 * i, 30, 2.0)] + [("blue", 50, 5, 70, 25, 3.0)] * (i % 2), stamp=i)
              for i in range(5)]
    pipeline = PerceptionPipeline.from_config(CONFIG)
    expected = [pipeline(f).features for f in scenes]
    with PerceptionProcess(CONFIG, workers=2) as pool:
        assert pool.workers == 2
        for f in scenes:
            pool.submit(f)
        got = [pool.result()[0] for _ in scenes]
        with pytest.raises(FalhError, match="no frame in flight"):
            pool.result()
    assert [g.tobytes() for g in got] == [e.tobytes() for e in expected]
    assert len({len(e) for e in expected}) == 2  # the scenes differ: an order mix-up would show
