"""Messages taken straight from subscription handles: the one module on rclpy's private API.

rclpy hands a subscription's messages to Python only through an executor turn, which
rebuilds a wait set over every entity of the node (parameter services, QoS events) and runs
one callback per message. That bounds a lockstep loop (one message each way per step) and
a recorder of the twins' kHz streams. So the loops here do what the executor does inside:
wait on a wait set of their subscriptions alone (``rclpy.impl.implementation_singleton``'s
``WaitSet``, no public class) and take from the subscription handles. The bench measures
what this keeps (``vib-twin bench --only recorder``: the recorder against a bare loop of
these takes; ``--only lockstep``: the rig and controller against a bare ping-pong).

Spin the node's executor now and then for its services: a turn may take a message too and
hand it to the subscription's callback, so that callback must handle a message the same way.
"""

from __future__ import annotations

import time
from contextlib import ExitStack
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

RECEIVED = "received_timestamp"  # the middleware's receive time (ns), what rosbag2 records


class Inbox:
    """Subscriptions of one node, read without executor turns; each message comes as the
    subscription was created (``raw=True``: the serialized bytes)."""

    def __init__(self, node: Node, subscriptions: list[Any] | None = None) -> None:
        self._context = node.context.handle
        # per subscription: its handle, the handle's take, the message type, raw
        self._takes: list[tuple[Any, Any, Any, bool]] = []
        self._wait_set: Any = None
        for subscription in subscriptions or []:
            self.add(subscription)

    def add(self, subscription: Any) -> int:
        """Read ``subscription`` too; its index in this inbox."""
        handle = subscription.handle
        self._takes.append(
            (handle, handle.take_message, subscription.msg_type, bool(subscription.raw))
        )
        self._wait_set = None  # rebuilt for the new count
        return len(self._takes) - 1

    def take(self, index: int = 0) -> Any | None:
        """The next queued message of subscription ``index``, or None."""
        handle, take, msg_type, raw = self._takes[index]
        with handle:
            item = take(msg_type, raw)
        return None if item is None else item[0]

    def take_queued(
        self, index: int, limit: int, stamp: str = RECEIVED
    ) -> tuple[list[int], list[Any]]:
        """Up to ``limit`` queued messages of subscription ``index`` and their ``stamp``
        from the middleware's message info (ns)."""
        handle, take, msg_type, raw = self._takes[index]
        stamps: list[int] = []
        messages: list[Any] = []
        with handle:
            for _ in range(limit):
                item = take(msg_type, raw)
                if item is None:
                    break
                message, info = item
                messages.append(message)
                stamps.append(info[stamp])
        return stamps, messages

    def take_all(self, limit: int = 1000) -> list[tuple[int, Any]]:
        """Every queued message (up to ``limit`` a subscription) as (index, message),
        subscription by subscription."""
        taken: list[tuple[int, Any]] = []
        for index in range(len(self._takes)):
            taken += ((index, message) for message in self.take_queued(index, limit)[1])
        return taken

    def wait(self, timeout_s: float) -> None:
        """Block until a subscription has a message queued or ``timeout_s`` passed."""
        if not self._takes:  # rcl refuses an empty wait set
            time.sleep(timeout_s)
            return
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(len(self._takes), 0, 0, 0, 0, 0, self._context)
        wait_set = self._wait_set
        with ExitStack() as held:
            wait_set.clear_entities()
            for handle, _, _, _ in self._takes:
                held.enter_context(handle)
                wait_set.add_subscription(handle)
            wait_set.wait(max(0, int(timeout_s * 1e9)))
