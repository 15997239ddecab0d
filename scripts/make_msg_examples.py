"""Write msg_examples/SYSTEM/: one message per topic of every twin's default scenario.

Each is the message stamped EXAMPLE_STAMP_NS (5 s into the run) or, for topics published
once (latched: the run description, the planned trajectory), that one message.

    python scripts/make_msg_examples.py

The files are in the YAML form ``ros2 topic pub TOPIC TYPE "$(cat FILE)"`` takes; tests
check them against the live nodes' output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from rclpy.serialization import deserialize_message

from vib_twin.ros_interface import TopicSpec, message_class, message_to_dict
from vib_twin.runs import TopicBatch
from vib_twin.systems import SYSTEMS, load_values

OUT = Path(__file__).resolve().parent.parent / "msg_examples"
EXAMPLE_STAMP_NS = 5_000_000_000


def example_path(system: str, topic: str) -> Path:
    return OUT / system / (topic.strip("/").replace("/", "__") + ".yaml")


def main() -> None:
    for cls in SYSTEMS.values():
        system = cls()
        values = load_values(system, None, {"duration": EXAMPLE_STAMP_NS * 1e-9 + 0.01})
        specs = {t.name: t for t in system.topics()}
        run = system.run(values)
        for batch in run.leading:  # latched: the one message
            write_example(system.name.value, str(values["scenario"]), specs, batch, 0)
        for segment in run.segments:
            for batch in segment.batches:
                found = np.flatnonzero(batch.stamp_ns == EXAMPLE_STAMP_NS)
                if found.size:
                    write_example(
                        system.name.value, str(values["scenario"]), specs, batch, int(found[0])
                    )
            if segment.batches and int(segment.batches[0].stamp_ns[-1]) > EXAMPLE_STAMP_NS:
                break


def write_example(
    system: str, scenario: str, specs: dict[str, TopicSpec], batch: TopicBatch, k: int
) -> None:
    """Message ``k`` of ``batch`` as msg_examples/SYSTEM/TOPIC.yaml."""
    topic, ns = batch.topic, int(batch.stamp_ns[k])
    msgtype = specs[topic].msgtype
    message = deserialize_message(batch.datas(k, k + 1)[0], message_class(msgtype))
    path = example_path(system, topic)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = (
        f"# {topic} [{msgtype}] at t = {ns * 1e-9:g} s of {system} / {scenario}\n"
        f'# ros2 topic pub {topic} {msgtype} "$(cat {path.name})"\n'
    )
    body = yaml.safe_dump(message_to_dict(message), sort_keys=False, default_flow_style=None)
    path.write_text(header + body)


if __name__ == "__main__":
    main()
