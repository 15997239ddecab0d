"""An offline run (:class:`vib_twin.runs.Run`) into a new bag: ``vib-twin simulate``'s one path.

The run's latched messages go first, then its segments, each dropped once written, so any
duration runs in the memory of one segment. Split bags (``max_duration_ns``): the writer
splits before the first message that would stretch a file over the limit, but a segment is
written topic by topic (or in rows of every topic), so left alone each topic would be cut at
its own place. A segment is therefore written in slices at the split instants
(:class:`_SplitPlan`): every file then holds every topic up to the same instant, the files a
message-by-message write in time order would make.

SIGINT and SIGTERM stop a run as :class:`~vib_twin.stopping.Stopped`, which closes the bag
marked cut short; one that arrives while the writer writes waits until the write returns
(the writer holds it: :meth:`vib_twin.stopping.Stop.held`), so the files and their counts
never disagree.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path

import numpy as np

from vib_twin.bag.errors import BagError
from vib_twin.bag.mcap_format import MESSAGE_HEAD
from vib_twin.bag.metadata import QosProfile
from vib_twin.bag.writer import BagWriter, Storage, typestore
from vib_twin.resources import size_text
from vib_twin.runs import Run, Segment, TopicBatch
from vib_twin.stopping import installed


class _SplitPlan:
    """Where the bag's next file begins, by the writer's rule: a file holds the stamps
    [lo, lo + max_duration), lo its earliest; the first later message opens the next."""

    def __init__(self, max_duration_ns: int | None) -> None:
        self.max_duration_ns = max_duration_ns
        self.lo: int | None = None  # the current file's earliest stamp

    def write(self, writer: BagWriter, batches: Sequence[TopicBatch]) -> None:
        """Write the batches, sliced at the split instants they cross."""
        if self.max_duration_ns is None:  # one file: nothing to slice
            writer.write_rows(batches)
            return
        nexts = [0] * len(batches)

        def left() -> list[int]:
            return [i for i, b in enumerate(batches) if nexts[i] < len(b.stamp_ns)]

        while remaining := left():
            if self.lo is None:
                self.lo = min(int(batches[i].stamp_ns[nexts[i]]) for i in remaining)
            part: list[TopicBatch] = []
            for i in remaining:
                batch, start = batches[i], nexts[i]
                end = np.searchsorted(batch.stamp_ns, self.lo + self.max_duration_ns, side="left")
                stop = max(start, int(end))
                if stop > start:
                    whole = start == 0 and stop == len(batch.stamp_ns)
                    part.append(batch if whole else batch.part(start, stop))
                    self.lo = min(self.lo, int(batch.stamp_ns[start]))
                    nexts[i] = stop
            writer.write_rows(part)
            rest = left()
            if rest:  # they open the next file, which begins at the earliest of them
                self.lo = min(int(batches[i].stamp_ns[nexts[i]]) for i in rest)


def _check(batch: TopicBatch, msgtypes: Mapping[str, str], known: Collection[str]) -> None:
    """Refuse what cannot be written (before the bag directory exists, for the first
    segment): an unknown topic or type, stamps that go backwards or below 0."""
    if batch.topic not in msgtypes:
        raise BagError(f"topic {batch.topic}: not among the run's topics {sorted(msgtypes)}")
    if msgtypes[batch.topic] not in known:
        raise BagError(
            f"topic {batch.topic}: message type {msgtypes[batch.topic]!r} is unknown to the "
            "ROS 2 Jazzy typestore; cannot record it"
        )
    stamps = batch.stamp_ns
    if len(stamps) != len(batch):
        raise BagError(f"topic {batch.topic}: {len(stamps)} stamps for {len(batch)} messages")
    if len(stamps) and int(stamps[0]) < 0:
        raise BagError(
            f"topic {batch.topic}: stamps from {int(stamps[0])} ns: a bag's log times cannot "
            "be negative"
        )
    if len(stamps) > 1 and bool(np.any(np.diff(stamps) < 0)):
        raise BagError(f"topic {batch.topic}: a segment's stamps go backwards; cannot write it")


# Bytes a message takes in a file besides its data: its MCAP record head and message-index
# entry (log time, offset); a sqlite3 row and its index take about as much.
MESSAGE_OVERHEAD = MESSAGE_HEAD.size + 16


def _check_disk(
    path: Path, run: Run, batches: Sequence[TopicBatch], compress: bool, overwrite: bool
) -> None:
    """Refuse (BagError, before the bag exists) a bag the free space of its filesystem
    cannot hold (with a bag it replaces, which goes as it starts): each topic's messages
    (one size per topic) as many as the first segment has, times the run's length over the
    segment's (a streamed run; one made whole is its first segment). zstd shrinks a bag by
    what its data allow: only an uncompressed bag is checked."""
    timed = [b for b in batches if len(b)]
    if compress or not timed:
        return
    lo = min(int(b.stamp_ns[0]) for b in timed)
    hi = max(int(b.stamp_ns[-1]) for b in timed)
    longest = max(len(b) for b in timed)
    span = (hi - lo) * 1e-9 * (1 + 1 / max(1, longest - 1))  # to the step after its last
    seconds = span if run.seconds is None or span <= 0 else run.seconds
    scale = 1.0 if run.seconds is None or span <= 0 else run.seconds / span
    need = scale * sum(len(b) * (b.part(0, 1).raw.shape[1] + MESSAGE_OVERHEAD) for b in timed)
    where = Path(path).absolute()
    while not where.exists() and where != where.parent:
        where = where.parent
    fs = os.statvfs(where)
    free = fs.f_bavail * fs.f_frsize
    if overwrite and path.is_dir() and not path.is_symlink():
        free += sum(f.stat().st_size for f in path.iterdir() if f.is_file())
    if need > free:
        raise BagError(
            f"bag {path}: {seconds:g} s of this run would take about {size_text(need)} on disk "
            f"(uncompressed); the filesystem of {where} has {size_text(free)} free: give a "
            f"shorter duration (at most about {seconds * free / need:.3g} s here) or write "
            "the bag elsewhere"
        )


def write_run(
    path: Path,
    run: Run,
    msgtypes: Mapping[str, str],
    wanted: Collection[str],
    storage: Storage = Storage.MCAP,
    compress: bool = False,
    max_duration_ns: int | None = None,
    *,
    overwrite: bool = False,
    qos: Mapping[str, Sequence[QosProfile]] | None = None,
    after_segment: Callable[[Segment, BagWriter], None] | None = None,
) -> int:
    """Write ``run`` (its ``wanted`` topics) into the new bag ``path``; the message count.
    An existing bag at ``path`` is replaced only with ``overwrite``. ``qos``: each topic's
    offered QoS profiles, for ``metadata.yaml``.

    The first segment is made before the bag directory is created, so a run that fails at
    once leaves nothing behind. Any exception or signal later closes the bag marked cut
    short (:meth:`BagWriter.close`) and propagates. ``after_segment`` is called once each
    segment is in the writer (the durability benchmark samples time and memory there)."""
    with installed():  # as under `vib-twin`: a signal is raised, held while the writer writes
        first = next(run.segments, None)
        leading = [b for b in run.leading if b.topic in wanted]
        known = typestore().fielddefs
        firsts = [] if first is None else [b for b in first.batches if b.topic in wanted]
        for batch in leading + ([] if first is None else list(first.batches)):
            _check(batch, msgtypes, known)
        _check_disk(Path(path), run, firsts, compress, overwrite)
        plan = _SplitPlan(max_duration_ns)
        profiles = qos or {}
        writer = BagWriter(
            path, storage, compress=compress, max_duration_ns=max_duration_ns, overwrite=overwrite
        )
        error: BaseException | None = None
        try:
            writer.open()  # in the try: a signal just after it still closes the bag
            for batch in leading:
                topic = batch.topic
                writer.add_topic(topic, msgtypes[topic], profiles.get(topic, ()))
                plan.write(writer, [batch])
            segment = first
            while segment is not None:
                batches = [b for b in segment.batches if b.topic in wanted]
                for batch in batches:
                    if segment is not first:
                        _check(batch, msgtypes, known)
                    topic = batch.topic
                    writer.add_topic(topic, msgtypes[topic], profiles.get(topic, ()))
                plan.write(writer, batches)
                if after_segment is not None:
                    after_segment(segment, writer)
                segment = next(run.segments, None)
        except BaseException as exc:
            error = exc
            raise
        finally:
            writer.close(error)
        return sum(writer.counts.values())
