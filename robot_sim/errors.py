"""User-facing errors of the simulator: bad input, not bugs."""


class SimError(ValueError):
    """A request the simulator cannot honour (unknown template, bad seed, impossible placement)."""
