"""Shared fixtures: small real worlds, built once per session where tests only read them."""
from __future__ import annotations

import pytest

from robot_sim.world import ApartmentConfig, build_apartment


@pytest.fixture(scope="session")
def two_room_apartment():
    apt = build_apartment(ApartmentConfig(seed=3, template="two_room"))
    yield apt
    apt.close()
