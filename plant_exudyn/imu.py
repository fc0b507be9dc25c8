"""The body's attitude sensor (IMU): roll, pitch, yaw against gravity and the body-frame angular velocity,
with settable white noise and constant bias.

    imu_rpy   = (roll, pitch, yaw) + bias_rpy + noise_rpy * N(0, 1)            (rad, ZYX as Sensors.body_rpy)
    imu_omega = R_NB^T omega_N + bias_omega + noise_omega * N(0, 1)           (rad/s, body frame B, a gyro)

The noise is drawn from one generator seeded by ``PlantConfig.imu_seed`` at every sensor sample (every macro
step), so a run is reproducible; with zero noise and bias the sensor reads the true values exactly.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .config import PlantConfig


class Imu:
    """The sensor of one plant (its own random generator, reset with the plant); ``rotation``: the
    description's R_NB(rpy) formula (``RobotDescription.rotation``)."""

    def __init__(self, config: PlantConfig, rotation: Callable[[np.ndarray], np.ndarray]):
        self._rotation = rotation
        self.noise_rpy = float(config.imu_noise_rpy)
        self.noise_omega = float(config.imu_noise_omega)
        self.bias_rpy = np.asarray(config.imu_bias_rpy, dtype=float)
        self.bias_omega = np.asarray(config.imu_bias_omega, dtype=float)
        self.seed = int(config.imu_seed)
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence."""
        self._rng = np.random.default_rng(self.seed)

    def read(self, rpy: np.ndarray, omega_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(imu_rpy, imu_omega) for the true attitude ``rpy`` and world angular velocity ``omega_world``."""
        omega_b = self._rotation(rpy).T @ omega_world
        a = rpy + self.bias_rpy
        w = omega_b + self.bias_omega
        if self.noise_rpy > 0.0:
            a = a + self.noise_rpy * self._rng.standard_normal(3)
        if self.noise_omega > 0.0:
            w = w + self.noise_omega * self._rng.standard_normal(3)
        return a, w

    def add_noise(self, imu_rpy: np.ndarray, imu_omega: np.ndarray) -> None:
        """Add this sample's noise in place to readings that already hold the true values plus bias (the
        compiled sensor kernel's output): the same draws, in the same order, as :meth:`read`."""
        if self.noise_rpy > 0.0:
            imu_rpy += self.noise_rpy * self._rng.standard_normal(3)
        if self.noise_omega > 0.0:
            imu_omega += self.noise_omega * self._rng.standard_normal(3)
