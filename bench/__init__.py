"""Benchmark runner of vib_twin (issue 6): each figure beside a baseline measured in the same run.

``vib-twin bench [--quick] [--json FILE]``; see :mod:`bench.commands`.
"""

import vib_twin  # noqa: F401  (first: it sets one BLAS thread before numpy loads)
