"""Rerun logging: the one place that knows entity paths (see docs/architecture in the notes)."""
