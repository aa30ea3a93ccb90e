"""One BLAS thread per cmpx process.

Every matrix cmpx hands to BLAS/LAPACK is small: the GP's kernel matrix is L x L
for L database entries (13-39 in the shipped experiments), the learner's
regression works on one kernel set of a few dozen weights at a time. On such
sizes OpenBLAS's worker threads only add their start-up and spin-waiting, and
they compete with the simulation threads (``nthread``) and with the other runs
that ``experiments/*.py`` and the test suite start side by side. Measured on a
2-core machine with three other processes running: ``cmpx loo`` at the default
settings took 74 s of wall time (38 s of CPU) with OpenBLAS's default of one
thread per core and 33 s (15 s of CPU) with one thread, with byte-identical
CSVs.
"""

from __future__ import annotations

import os

#: Environment variables through which a user chooses the BLAS thread count
#: themselves; if any is set, cmpx leaves the count alone.
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS")


def one_blas_thread() -> bool:
    """Limit every loaded BLAS library to one thread, unless the user chose a count.

    Returns
    -------
    bool
        True if the limit was applied; False if one of :data:`THREAD_VARIABLES`
        is set in the environment (the user's choice stands).

    Notes
    -----
    threadpoolctl changes the thread count of the libraries already loaded
    (numpy's and scipy's OpenBLAS), so this works after numpy is imported,
    which setting ``OPENBLAS_NUM_THREADS`` at that point would not. The limit
    stays for the rest of the process.
    """
    if any(os.environ.get(name) for name in THREAD_VARIABLES):
        return False
    import numpy  # noqa: F401  loads numpy's BLAS so that the limit reaches it
    import scipy.linalg  # noqa: F401  scipy ships its own OpenBLAS
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")
    return True
