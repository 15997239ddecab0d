"""Benchmark runner of vib_twin (issue 6): each figure beside a baseline measured in the same run.

``vib-twin bench [--quick] [--json FILE]``; see :mod:`vib_twin.bench.commands`. Nothing here is
imported by ``vib-twin`` until the ``bench`` verb runs (:mod:`vib_twin.bench.arguments` holds
its options).
"""
