"""User-facing errors of scenarios and the CLI."""


class ScenarioError(ValueError):
    """A malformed scenario file or CLI request; the message names the file and field."""
