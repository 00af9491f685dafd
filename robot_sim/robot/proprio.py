"""Proprioceptive sensors: z gyro with white noise and a random-walk bias, quantised wheel encoders.

Both report what happened over the sampling interval (the gyro as a mean rate from the true
heading change, like a delta-angle IMU output; encoders as tick counts), so sampling them at the
filter rate loses no motion between samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim.errors import SimError
from robot_sim.robot.frames import wrap_angle


@dataclass(frozen=True)
class GyroConfig:
    noise_density: float = 0.0015        # rad/s/sqrt(Hz)  (white rate noise, BMI055-class)
    bias_initial_std: float = 0.003      # rad/s turn-on bias
    bias_random_walk: float = 0.0002     # rad/s/sqrt(s)

    def __post_init__(self):
        for name in ("noise_density", "bias_initial_std", "bias_random_walk"):
            if getattr(self, name) < 0:
                raise SimError(f"GyroConfig.{name} must be >= 0")


@dataclass(frozen=True)
class EncoderConfig:
    ticks_per_revolution: int = 2048
    tick_noise_std: float = 0.5          # ticks of jitter per sample (edge timing, backlash)

    def __post_init__(self):
        if self.ticks_per_revolution < 1:
            raise SimError("EncoderConfig.ticks_per_revolution must be >= 1")


class Gyro:
    def __init__(self, cfg: GyroConfig, rng: np.random.Generator, yaw0: float):
        self.cfg = cfg
        self.rng = rng
        self.bias = rng.normal(0.0, cfg.bias_initial_std)
        self._yaw = yaw0

    def sample(self, true_yaw: float, dt: float) -> float:
        """Mean z rate over the last dt seconds, rad/s, with noise and bias."""
        rate = wrap_angle(true_yaw - self._yaw) / dt
        self._yaw = true_yaw
        self.bias += self.rng.normal(0.0, self.cfg.bias_random_walk * math.sqrt(dt))
        return rate + self.bias + self.rng.normal(0.0, self.cfg.noise_density / math.sqrt(dt))


class WheelEncoders:
    def __init__(self, cfg: EncoderConfig, rng: np.random.Generator, angles0: tuple[float, float]):
        self.cfg = cfg
        self.rng = rng
        self._scale = cfg.ticks_per_revolution / (2 * math.pi)
        self._last = self._count(angles0)

    def _count(self, angles) -> np.ndarray:
        return np.floor(np.asarray(angles) * self._scale
                        + self.rng.normal(0.0, self.cfg.tick_noise_std, 2))

    def sample(self, true_angles: tuple[float, float]) -> tuple[float, float]:
        """Wheel rotation (left, right) since the last sample, radians, as the encoders saw it."""
        count = self._count(true_angles)
        delta = (count - self._last) / self._scale
        self._last = count
        return float(delta[0]), float(delta[1])
