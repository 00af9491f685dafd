"""Seeded procedural apartments with furniture and household objects, and their ground truth."""
from robot_sim.world.apartment import Apartment, ApartmentConfig, FreeSpaceGrid, Relocation, body_aabb, build_apartment
from robot_sim.world.layout import TEMPLATES, Room
from robot_sim.world.registry import ObjectRecord, ObjectRegistry

__all__ = ["Apartment", "ApartmentConfig", "FreeSpaceGrid", "Relocation", "build_apartment", "body_aabb", "TEMPLATES",
           "Room", "ObjectRecord", "ObjectRegistry"]
