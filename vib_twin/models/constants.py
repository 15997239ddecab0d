"""Physical constants shared by the models."""

from __future__ import annotations

STANDARD_GRAVITY = 9.80665  # m/s^2 (CGPM 1901): what accelerometers are calibrated against
