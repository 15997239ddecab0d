"""White Gaussian sensor noise, reproducible from one seed (``noise_seed``, ``--noise-seed``).

Each (topic, field) has its own stream: ``Generator(PCG64(SeedSequence(seed, spawn_key=
(crc32("TOPIC FIELD"),))))``, so a topic's noise depends on the seed and its name alone, not on
which other topics a twin publishes or in what order. A stream's draws are taken in sample
order, three per IMU vector (x, y, z) or one per joint, so the offline run (all samples at
once) and a live node (one sample at a time) of the same seed draw the same numbers.

* IMU (REP-145 variances, ``imu.*_variance``): angular velocity and linear acceleration get
  N(0, variance) per axis; the orientation is turned by a small body-frame rotation whose
  rotation vector is N(0, orientation variance) per axis, and stays a unit quaternion.
* Joint positions: N(0, std^2) per joint (``position_noise``, the std in m or rad).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vib_twin.ros_interface import ImuColumns

FloatArray = NDArray[np.float64]

NO_NOISE = -1  # noise_seed of a run without noise (the default)
SEED_MAX = 10**9  # as the broadband scenario's seed


def stream(seed: int, topic: str, field: str) -> np.random.Generator:
    """The noise stream of ``field`` of ``topic`` for ``seed`` (>= 0)."""
    key = zlib.crc32(f"{topic} {field}".encode())
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(key,))))


def small_rotations(quaternion_xyzw: FloatArray, rotation_vector: FloatArray) -> FloatArray:
    """Each quaternion turned by its body-frame rotation vector (q * exp(r)), normalised."""
    angle = np.linalg.norm(rotation_vector, axis=1)
    half = 0.5 * angle
    # sin(a/2)/a, its limit 1/2 at a = 0
    scale = np.where(angle > 0.0, np.sin(half) / np.where(angle > 0.0, angle, 1.0), 0.5)
    dx, dy, dz = (rotation_vector * scale[:, None]).T
    dw = np.cos(half)
    x, y, z, w = quaternion_xyzw.T
    out = np.stack(
        [
            w * dx + x * dw + y * dz - z * dy,
            w * dy - x * dz + y * dw + z * dx,
            w * dz + x * dy - y * dx + z * dw,
            w * dw - x * dx - y * dy - z * dz,
        ],
        axis=1,
    )
    return np.asarray(out / np.linalg.norm(out, axis=1)[:, None], dtype=np.float64)


class SensorNoise:
    """The noise of one run (or one live node) of ``seed``: each stream made at first use and
    drawn on in sample order from then on."""

    def __init__(self, seed: int) -> None:
        if seed < 0:
            raise ValueError(f"noise seed {seed}: >= 0 (noise_seed = {NO_NOISE}: no noise)")
        self.seed = seed
        self._streams: dict[tuple[str, str], np.random.Generator] = {}

    def draw(self, topic: str, field: str, shape: tuple[int, ...]) -> FloatArray:
        """The next standard normal samples of the stream, row-major in ``shape``."""
        gen = self._streams.get((topic, field))
        if gen is None:
            gen = self._streams[(topic, field)] = stream(self.seed, topic, field)
        return gen.standard_normal(shape)

    def imu(self, topic: str, columns: ImuColumns) -> ImuColumns:
        """``columns`` with white noise of its own stated variances."""
        var_o, var_w, var_a = columns.variances
        n = len(columns)
        rotation = np.sqrt(var_o) * self.draw(topic, "orientation", (n, 3))
        rate = np.sqrt(var_w) * self.draw(topic, "angular_velocity", (n, 3))
        force = np.sqrt(var_a) * self.draw(topic, "linear_acceleration", (n, 3))
        return replace(
            columns,
            orientation_xyzw=small_rotations(columns.orientation_xyzw, rotation),
            angular_velocity=columns.angular_velocity + rate,
            linear_acceleration=columns.linear_acceleration + force,
        )

    def positions(self, topic: str, position: FloatArray, std: float) -> FloatArray:
        """Joint positions (one row per message) with N(0, std^2) added to each (std 0:
        as they are, and nothing drawn)."""
        if std == 0.0:
            return position
        return np.asarray(position + std * self.draw(topic, "position", position.shape))


def noise_seed(values: Mapping[str, object]) -> int:
    """A run's validated ``noise_seed`` (an int64 parameter: exact, not through a float)."""
    seed = values["noise_seed"]
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"noise_seed = {seed!r} is not an integer")
    return seed


def run_noise(values: Mapping[str, object]) -> SensorNoise | None:
    """The noise of a run of these parameters; None for ``noise_seed`` = :data:`NO_NOISE`."""
    seed = noise_seed(values)
    return None if seed == NO_NOISE else SensorNoise(seed)
