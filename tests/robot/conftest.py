import pybullet as p
import pytest

from tests.robot.fixture_world import build_fixture_world


@pytest.fixture
def world():
    w = build_fixture_world()
    yield w
    w.close()


@pytest.fixture
def empty_client():
    """A client with nothing in it (no floor), for camera geometry tests."""
    client = p.connect(p.DIRECT)
    yield client
    p.disconnect(client)


@pytest.fixture
def world_without_walls():
    w = build_fixture_world(boxes=False, walls=False)
    yield w
    w.close()
