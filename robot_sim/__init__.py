"""PyBullet apartments and the simulated robot. Imports nothing from falh or scenarios."""
from robot_sim._quiet_import import import_pybullet_quietly

import_pybullet_quietly()
