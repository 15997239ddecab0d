"""Message columns (``vib_twin.ros_interface``) to CDR bytes, a whole topic at once.

Each kind of columns has a fixed CDR layout (:mod:`vib_twin.bag.cdr`); values equal in every
message of the batch (an IMU's covariances) go into the template once, the rest is assigned
a column at a time. ``encode(columns)[k]`` is the CDR of ``columns.message(k)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vib_twin.bag.cdr import (
    CdrLayout,
    Rows,
    clock_layout,
    imu_layout,
    joint_state_layout,
    row_bytes,
    set_stamps,
    wrench_stamped_layout,
)
from vib_twin.ros_interface import ClockColumns, ImuColumns, MessageColumns, WrenchColumns

ALL = slice(None)


def layout_of(columns: MessageColumns) -> CdrLayout:
    if isinstance(columns, ClockColumns):
        return clock_layout()
    if isinstance(columns, ImuColumns):
        return imu_layout(columns.frame_id)
    if isinstance(columns, WrenchColumns):
        return wrench_stamped_layout(columns.frame_id)
    return joint_state_layout(
        columns.names,
        columns.position.shape[1],
        columns.velocity.shape[1],
        0 if columns.effort is None else columns.effort.shape[1],
        columns.frame_id,
    )


def _diagonal(variance: float) -> NDArray[np.float64]:
    """A 3x3 covariance with ``variance`` on the diagonal, row-major (as ``ImuColumns.message``)."""
    return np.diag([float(variance)] * 3).ravel()


def template(columns: MessageColumns, layout: CdrLayout) -> NDArray[np.uint8]:
    """The bytes every message of ``columns`` shares: the layout's constant bytes plus the
    values that do not change from message to message."""
    row = layout.empty(1)
    if isinstance(columns, ImuColumns):
        var_o, var_w, var_a = columns.variances
        row["orientation_covariance"] = _diagonal(var_o)
        row["angular_velocity_covariance"] = _diagonal(var_w)
        row["linear_acceleration_covariance"] = _diagonal(var_a)
    return row.view(np.uint8).copy()


def fill(rows: Rows, columns: MessageColumns, what: str, part: slice = ALL) -> None:
    """Assign the per-message values of messages ``part`` of ``columns`` into ``rows``
    (which hold the template already)."""
    set_stamps(rows, columns.stamp_ns[part], what)
    if isinstance(columns, ClockColumns):
        return
    if isinstance(columns, ImuColumns):
        rows["orientation"] = columns.orientation_xyzw[part]
        rows["angular_velocity"] = columns.angular_velocity[part]
        rows["linear_acceleration"] = columns.linear_acceleration[part]
        return
    if isinstance(columns, WrenchColumns):
        rows["force"] = columns.force[part]
        rows["torque"] = columns.torque[part]
        return
    for name, values in (
        ("position", columns.position),
        ("velocity", columns.velocity),
        ("effort", columns.effort),
    ):
        if values is not None and values.shape[1]:
            rows[name] = values[part]


def encode(columns: MessageColumns, what: str = "") -> Rows:
    """The CDR bytes of every message of ``columns``: row k = message k."""
    layout = layout_of(columns)
    rows = np.empty(len(columns), dtype=layout.dtype)
    row_bytes(rows)[:] = template(columns, layout)
    fill(rows, columns, what or columns.msgtype)
    return rows


def encode_bytes(columns: MessageColumns, what: str = "") -> NDArray[np.uint8]:
    """:func:`encode` as an (n, message size) byte array: row k = message k's CDR."""
    return row_bytes(encode(columns, what))
