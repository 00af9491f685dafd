"""PyBullet apartments and the simulated robot. Imports nothing from falh or scenarios."""
