"""Errors of the bag layer."""

from __future__ import annotations

import re

from vib_twin.errors import VibTwinError


def one_line(exc: BaseException) -> str:
    """An exception's text on one line, without the C++ source location rclpy appends."""
    text = re.sub(r"\s+", " ", str(exc)).strip() or type(exc).__name__
    return re.sub(r",? at /\S+:\d+\.?$", "", text)


class BagError(VibTwinError):
    """A bag cannot be written or read as asked; the message names the bag and topic."""


class BagWriteError(BagError):
    """Writing stopped part-way (no space left, an I/O error); the bag was closed holding
    what had reached its files whole. The message names the bag, the file, the OS error
    and what the bag holds."""

    def __init__(self, message: str, kept_messages: int, written_messages: int) -> None:
        super().__init__(message)
        self.kept_messages = kept_messages
        self.written_messages = written_messages
