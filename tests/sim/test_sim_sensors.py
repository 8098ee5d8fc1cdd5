"""The rate gyro behind OMEGA: scaling, clamping, Kalibr-style noise, repeatability."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import BARE, NO_GRAVITY, lockstep, wrench

from airobots.models.vehicle import GyroParams
from airobots.sim.sensors import Gyro

PERIOD_NS = 10_000_000


def _gyro(noise: float = 0.0, walk: float = 0.0, seed: int = 7) -> Gyro:
    return Gyro(GyroParams(8.0, noise, walk, seed), PERIOD_NS)


def test_counts_follow_protocol_scaling_and_clamp() -> None:
    g = _gyro()
    # v = 512 + omega * 512 / omega_fs; omega_fs = 8 rad/s
    assert g.to_counts(np.array([0.0, 1.0, -2.0])) == (512, 576, 384)
    assert g.to_counts(np.array([100.0, -100.0, 8.0])) == (1024, 0, 1024)


def test_noise_off_returns_the_true_rate() -> None:
    rate = np.array([0.1, -0.2, 0.3])
    assert np.array_equal(_gyro().sample(rate), rate)


def test_white_noise_has_density_over_sqrt_dt() -> None:
    g = _gyro(noise=0.01)
    samples = np.array([g.sample(np.zeros(3)) for _ in range(4000)])
    expected = 0.01 / math.sqrt(0.01)  # 0.1 rad/s at 100 Hz
    assert samples.std(axis=0) == pytest.approx([expected] * 3, rel=0.05)
    assert np.all(np.abs(samples.mean(axis=0)) < 4 * expected / math.sqrt(4000))


def test_bias_random_walk_steps_have_density_times_sqrt_dt() -> None:
    g = _gyro(walk=0.01)
    biases = []
    for _ in range(4000):
        g.sample(np.zeros(3))
        biases.append(g.bias_rad_s.copy())
    steps = np.diff(np.array(biases), axis=0)
    assert steps.std(axis=0) == pytest.approx([0.01 * math.sqrt(0.01)] * 3, rel=0.05)


def test_seeded_noise_repeats_after_reset() -> None:
    g = _gyro(noise=0.01, walk=0.001)
    first = [g.sample(np.zeros(3)).tolist() for _ in range(10)]
    g.reset()
    again = [g.sample(np.zeros(3)).tolist() for _ in range(10)]
    other = _gyro(noise=0.01, walk=0.001, seed=8)
    assert first == again
    assert first != [other.sample(np.zeros(3)).tolist() for _ in range(10)]


def test_omega_packets_report_the_body_rate_over_udp() -> None:
    start = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, -2.0]}
    with lockstep(vehicle=start, scene=NO_GRAVITY, **BARE) as (sim, _, client):
        for k in range(1, 21):
            _, omega, _ = client.step(wrench(tx=0.05, tz=-0.04, ts=k))
        true = sim.vehicle_state().rate_frd_rad_s
    assert true[0] == pytest.approx(0.05 * 0.2 / 0.025, rel=0.01)  # tau t / I
    assert (omega.vx, omega.vy, omega.vz) == tuple(
        min(1024, max(0, math.floor(512 + w * 64 + 0.5))) for w in true
    )
    assert omega.vx > 512 and omega.vz < 512  # FRD signs: +roll rate, -yaw rate
