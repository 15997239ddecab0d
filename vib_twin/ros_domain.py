"""A private ROS 2 domain per run: a random domain ID that nothing on this host uses.

    python -m vib_twin.ros_domain [--owner PID]

prints the ROS domain ID a run should use: ``ROS_DOMAIN_ID`` as is when it is set (checked
to be a domain ID), otherwise a random *free* one, reserved for the owner process (default:
the caller's parent, e.g. the launch script) as long as that process lives. Errors: one line
on stderr, exit status 2.

"Free" means two things, both required:

* No DDS participant on this host has a port of the domain bound. RTPS (Fast DDS, Cyclone
  DDS) puts domain ``d`` at UDP ports ``7400 + 250 d`` onwards: multicast discovery
  ``+0``, user multicast ``+1``, and per participant ``p`` metatraffic unicast ``+10 + 2p``
  and user unicast ``+11 + 2p`` (ROS 2 docs "The ROS_DOMAIN_ID"; Fast DDS "Well Known
  Ports"). Any UDP socket in ``[7400 + 250 d, 7650 + 250 d)`` of ``/proc/net/udp{,6}``
  marks the domain in use (localhost-only Fast DDS binds just the unicast ports).
* No live vib_twin run has reserved it: a reservation is a file ``<d>.lock`` under
  :data:`LOCK_DIR` naming its owner (pid and start time, so a reused pid is not mistaken
  for it), valid while the owner lives or until :func:`release_domain`. It covers the
  seconds before the nodes have bound their ports, and the gaps between the nodes of a test
  session. Choosing is serialized by an ``flock`` on the directory's guard file, so two runs
  started at the same moment never get the same domain; the kernel drops that lock if a
  chooser dies.

IDs are drawn from 1-101: 0-101 are the IDs the ROS 2 docs call safe on Linux (higher ones
reach the ephemeral port range 32768+), and 0 is the default a robot on the network likely
uses.
"""

from __future__ import annotations

import argparse
import errno
import fcntl
import os
import random
import socket
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from vib_twin.errors import VibTwinError

PORT_BASE = 7400  # RTPS PB
DOMAIN_GAIN = 250  # RTPS DG: ports per domain
PARTICIPANT_PORTS = (0, 10)  # offsets of multicast discovery and participant 0's unicast
FREE_CHOICE = range(1, 102)  # safe on Linux, without the default domain 0
MAX_DOMAIN_ID = 232  # the highest ID rmw accepts (its ports still fit below 65536)
LOCK_DIR = Path("/tmp/vib_twin-ros-domains")
GUARD = ".guard"
UDP_TABLES = (Path("/proc/net/udp"), Path("/proc/net/udp6"))


class RosDomainError(VibTwinError):
    """ROS_DOMAIN_ID is not a domain ID, or every domain on this host is in use."""


@dataclass(frozen=True)
class RunDomain:
    domain_id: int
    given: bool  # taken from ROS_DOMAIN_ID rather than chosen


def domain_ports(domain_id: int) -> range:
    """Every UDP port RTPS may bind for ``domain_id`` (up to participant 119)."""
    start = PORT_BASE + DOMAIN_GAIN * domain_id
    return range(start, start + DOMAIN_GAIN)


def domain_of_port(port: int) -> int | None:
    """The domain whose port range holds ``port``; None below the first domain."""
    return None if port < PORT_BASE else (port - PORT_BASE) // DOMAIN_GAIN


def bound_udp_ports() -> set[int] | None:
    """Local ports of every UDP socket in this network namespace, None if unreadable."""
    ports: set[int] = set()
    readable = False
    for table in UDP_TABLES:
        try:
            lines = table.read_text().splitlines()[1:]  # first line: the column names
        except OSError:
            continue
        readable = True
        for line in lines:
            fields = line.split()
            if len(fields) > 1:  # "sl local_address:port ..." in hexadecimal
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports if readable else None


def _port_taken(port: int) -> bool:
    """A bind attempt: fails if any socket holds the port (ours asks for no reuse)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("", port))
        except OSError as error:
            return error.errno == errno.EADDRINUSE
    return False


def domains_in_use(candidates: Iterable[int]) -> set[int]:
    """The candidate domains with a DDS port bound on this host."""
    wanted = set(candidates)
    ports = bound_udp_ports()
    if ports is None:  # no /proc: probe discovery and participant 0's port per domain
        return {
            d for d in wanted if any(_port_taken(domain_ports(d)[k]) for k in PARTICIPANT_PORTS)
        }
    return {d for p in ports if (d := domain_of_port(p)) is not None and d in wanted}


def _start_time(pid: int) -> str | None:
    """The process' start time (clock ticks since boot), None if it does not exist."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2 :].split()[19]  # field 22; the name may hold spaces


def _owner_tag(pid: int) -> str:
    start = _start_time(pid)
    if start is None:
        raise RosDomainError(f"cannot reserve a ROS domain for process {pid}: no such process")
    return f"{pid} {start}\n"


def _reservation_live(lock: Path) -> bool:
    try:
        pid, start = lock.read_text().split()
        return _start_time(int(pid)) == start
    except (OSError, ValueError):
        return False  # unreadable or half-written by a chooser that died: not a reservation


def reserved_domains(lock_dir: Path = LOCK_DIR) -> set[int]:
    """Domains reserved by a live owner."""
    return {
        int(lock.stem)
        for lock in lock_dir.glob("*.lock")
        if lock.stem.isdigit() and _reservation_live(lock)
    }


def reserve_free_domain(
    owner: int | None = None,
    lock_dir: Path = LOCK_DIR,
    rng: random.Random | None = None,
    choice: Iterable[int] = FREE_CHOICE,
) -> int:
    """A random domain of ``choice`` no DDS port uses and no live run has reserved,
    reserved for ``owner`` (default: this process) while it lives."""
    owner = os.getpid() if owner is None else owner
    tag = _owner_tag(owner)
    rng = rng or random.Random()
    guard = _open_guard(lock_dir)
    try:
        fcntl.flock(guard, fcntl.LOCK_EX)  # one chooser at a time on this host
        candidates = sorted(set(choice))
        busy = domains_in_use(candidates) | reserved_domains(lock_dir)
        free = [d for d in candidates if d not in busy]
        while free:
            domain = free.pop(rng.randrange(len(free)))
            if _write_reservation(lock_dir, domain, tag):
                return domain
        raise RosDomainError(
            f"every ROS domain {candidates[0]}-{candidates[-1]} is in use on this host (DDS "
            f"ports bound or reserved in {lock_dir}): set ROS_DOMAIN_ID to choose one"
        )
    finally:
        os.close(guard)  # releases the flock


def release_domain(domain: int, owner: int | None = None, lock_dir: Path = LOCK_DIR) -> None:
    """End ``owner``'s (default: this process') reservation of ``domain``; nothing if the
    domain is not reserved for it. For an owner that runs one experiment after another."""
    tag = _owner_tag(os.getpid() if owner is None else owner)
    lock = lock_dir / f"{domain}.lock"
    try:
        guard = os.open(lock_dir / GUARD, os.O_RDONLY)
    except OSError:
        return  # no lock directory: nothing was reserved
    try:
        fcntl.flock(guard, fcntl.LOCK_EX)
        if lock.read_text() == tag:
            lock.unlink()
    except OSError:
        pass  # no such reservation
    finally:
        os.close(guard)


def _open_guard(lock_dir: Path) -> int:
    """The lock directory's guard file (made if need be), opened for ``flock``."""
    try:
        lock_dir.mkdir(parents=True, exist_ok=True)
        if lock_dir.stat().st_uid == os.getuid():
            lock_dir.chmod(0o1777)  # every user's runs share it, like /tmp
        return os.open(lock_dir / GUARD, os.O_RDONLY | os.O_CREAT, 0o666)
    except OSError as error:
        raise RosDomainError(
            f"cannot use the ROS domain lock directory {lock_dir}: {error.strerror}; "
            "set ROS_DOMAIN_ID to choose a domain"
        ) from error


def _write_reservation(lock_dir: Path, domain: int, tag: str) -> bool:
    """Write the lock atomically (readers never see half of it); False if another user's
    stale lock cannot be replaced."""
    partial = lock_dir / f".{domain}.{os.getpid()}.tmp"
    try:
        partial.write_text(tag)
        partial.replace(lock_dir / f"{domain}.lock")
    except OSError:
        partial.unlink(missing_ok=True)
        return False
    return True


def parse_domain_id(text: str, unset: str = "for a free private domain") -> int:
    """A ROS_DOMAIN_ID value as rmw takes it: an integer 0-232; ``unset`` says what
    leaving it unset gives the caller (a launch script: a free domain; a node: 0)."""
    try:
        domain = int(text.strip())
    except ValueError:
        domain = -1
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise RosDomainError(
            f"ROS_DOMAIN_ID={text!r} is not a ROS domain ID: valid are the integers "
            f"0-{MAX_DOMAIN_ID} (0-{FREE_CHOICE[-1]} are safe on Linux), or unset {unset}"
        )
    return domain


def run_domain(
    environ: Mapping[str, str] | None = None,
    owner: int | None = None,
    lock_dir: Path = LOCK_DIR,
) -> RunDomain:
    """ROS_DOMAIN_ID as given, else a free domain reserved for ``owner``."""
    given = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "")
    if given.strip():  # an empty value means the default to rmw: treated as unset
        return RunDomain(parse_domain_id(given), given=True)
    return RunDomain(reserve_free_domain(owner, lock_dir), given=False)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m vib_twin.ros_domain",
        description="Print ROS_DOMAIN_ID if set, else reserve and print a free ROS domain.",
    )
    parser.add_argument(
        "--owner",
        type=int,
        default=os.getppid(),
        help="process the reservation lasts for (default: the caller)",
    )
    args = parser.parse_args(argv)
    try:
        print(run_domain(owner=args.owner).domain_id)
    except RosDomainError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
