"""vib_twin: ROS 2 digital twins for vibration engineering."""

import os

__version__ = "0.1.0"

# The twins' matrix products are long and thin (samples x a few DOFs): BLAS threads give
# them nothing and, on a machine whose cores are busy (a live node, a recorder, a sweep's
# workers), their spin-waits made a 1 ms simulation take 10-20 ms. One BLAS thread per
# process unless the user says otherwise; it only takes effect if numpy is not yet loaded.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# A console script's signals from its first import on (vib_twin.stopping: one line, no
# traceback); nothing changes for other programs importing vib_twin.
from vib_twin.stopping import while_starting  # noqa: E402

while_starting()
