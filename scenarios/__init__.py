"""Composes world, robot, FALH and navigation into scenarios, evaluation and the CLI."""
