"""A measured record as the time-history fit sees it: the outputs a bag measured, and the
twin's prediction of the same samples from the bag's measured inputs.

One implementation per twin (``cab_record``, ``table_record``, ``joint_record``); the fit
(``time_fit``) knows only this Protocol.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np

from vib_twin.config import ParameterValue


class RecordModel(Protocol):
    """``channels``: the measured outputs, each ``"TOPIC FIELD"`` (e.g. ``"/seat/imu
    linear_acceleration.z"``); ``measured``: their samples, shape (samples, channels), finite;
    ``predict(values)``: the model's value of every measured sample, the same shape, for a
    whole parameter set ``values`` (schema keys, as ``TwinSystem`` takes them)."""

    @property
    def channels(self) -> tuple[str, ...]: ...

    @property
    def measured(self) -> np.ndarray: ...

    def predict(self, values: Mapping[str, ParameterValue]) -> np.ndarray: ...
