"""User-facing errors of FALH: bad frames, queries, configs or memory files."""


class FalhError(ValueError):
    """Input FALH refuses (mismatched frame shapes, corrupt memory file, unknown backend...)."""
