"""User-facing errors of navigation: bad goals, poses or planner names."""


class NavigationError(ValueError):
    """A navigation request that cannot be served (goal outside the map, NaN pose...)."""
