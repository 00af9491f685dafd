"""Occupancy mapping, OMPL planning, path following and exploration on grids and poses."""
