"""Simulated sensors: the rate gyro behind OMEGA.

The gyro follows Kalibr's IMU noise model (continuous-time densities of the
vehicle file's `[gyro]` table): at a sample period dt the white noise has a
standard deviation `noise_density / sqrt(dt)` and the bias walks by
`bias_random_walk * sqrt(dt)` per sample. Both are off (0) by default. The
generator is seeded from the vehicle file, so runs repeat bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from airobots.codecs import Omega
from airobots.models.vehicle import GyroParams

OMEGA_CENTRE = 512
OMEGA_MAX = 1024


class Gyro:
    """Body-rate gyro (FRD, rad/s) with optional white noise and bias random walk."""

    def __init__(self, params: GyroParams, sample_period_ns: int) -> None:
        self.params = params
        self._dt_s = sample_period_ns * 1e-9
        self.reset()

    def reset(self) -> None:
        """Restart the noise generator from its seed and zero the bias."""
        self._rng = np.random.default_rng(self.params.seed)
        self.bias_rad_s: NDArray[np.float64] = np.zeros(3)

    def sample(self, rate_frd_rad_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """One measurement in rad/s (FRD) of the true body rate `rate_frd_rad_s`."""
        p = self.params
        measured = np.asarray(rate_frd_rad_s, dtype=np.float64)
        if p.bias_random_walk_rad_s2_sqrt_hz > 0.0:
            step = p.bias_random_walk_rad_s2_sqrt_hz * math.sqrt(self._dt_s)
            self.bias_rad_s = self.bias_rad_s + step * self._rng.standard_normal(3)
            measured = measured + self.bias_rad_s
        if p.noise_density_rad_s_sqrt_hz > 0.0:
            sigma = p.noise_density_rad_s_sqrt_hz / math.sqrt(self._dt_s)
            measured = measured + sigma * self._rng.standard_normal(3)
        return measured

    def to_counts(self, rate_frd_rad_s: NDArray[np.float64]) -> tuple[int, int, int]:
        """OMEGA counts of a rate: v = 512 + omega * 512 / omega_fs, rounded, clamped to 0..1024."""
        scale = OMEGA_CENTRE / self.params.omega_fs_rad_s
        out = []
        for w in rate_frd_rad_s:
            v = math.floor(OMEGA_CENTRE + float(w) * scale + 0.5)
            out.append(min(OMEGA_MAX, max(0, v)))
        return out[0], out[1], out[2]

    def omega_packet(self, rate_frd_rad_s: NDArray[np.float64], timestamp: int) -> Omega:
        """The OMEGA packet of one (already sampled) measurement."""
        vx, vy, vz = self.to_counts(rate_frd_rad_s)
        return Omega(vx, vy, vz, timestamp)
