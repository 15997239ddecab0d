"""A measured record as the time-history fit sees it: the outputs a bag measured, and the
twin's prediction of the same samples from the bag's measured inputs.

One implementation per twin (``cab_record``, ``table_record``, ``joint_record``); the fit
(``time_fit``) knows only this Protocol.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Protocol

import numpy as np

from vib_twin.bag.errors import BagError
from vib_twin.config import ParameterValue

if TYPE_CHECKING:
    from vib_twin.bag.reader import Bag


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


def require_topics(bag: Bag, needed: Mapping[str, str], system: str) -> None:
    """BagError naming the first topic of ``needed`` (topic -> what it is) the bag lacks,
    and everything the twin needs."""
    for topic in needed:
        if not bag.topics.get(topic, ("", 0))[1]:
            wants = "; ".join(f"{t} ({what})" for t, what in needed.items())
            raise BagError(
                f"bag {bag.path} has no {topic} messages: calibrate {system} --bag needs {wants}"
            )


def uniform_step(stamps: np.ndarray, topic: str, bag: Bag) -> float:
    """The sample step (s) of uniformly stamped samples; BagError otherwise."""
    if stamps.size < 3:
        raise BagError(f"bag {bag.path}: {topic} has {stamps.size} samples; a fit needs >= 3")
    steps = np.diff(stamps.astype(np.float64))
    dt = float(np.median(steps))
    if dt <= 0.0 or np.max(np.abs(steps - dt)) > 1e-3 * dt + 1.0:
        raise BagError(
            f"bag {bag.path}: {topic} is not uniformly stamped (steps {steps.min():.0f} to "
            f"{steps.max():.0f} ns); the fit runs the model at one step"
        )
    return dt * 1e-9


def on_stamps(
    stamps: np.ndarray, samples: np.ndarray, at: np.ndarray, topic: str, bag: Bag
) -> np.ndarray:
    """``samples`` (rows at ``stamps``) at the stamps ``at``: the rows themselves where the
    stamps are the same, else linearly interpolated; BagError where ``at`` leaves their span."""
    if stamps.shape == at.shape and np.array_equal(stamps, at):
        return samples
    if at[0] < stamps[0] or at[-1] > stamps[-1]:
        raise BagError(
            f"bag {bag.path}: {topic} does not span the input's samples "
            f"({stamps[0]} to {stamps[-1]} ns, the input {at[0]} to {at[-1]} ns)"
        )
    t, s = (stamps - at[0]).astype(np.float64), (at - at[0]).astype(np.float64)
    return np.column_stack([np.interp(s, t, samples[:, j]) for j in range(samples.shape[1])])
