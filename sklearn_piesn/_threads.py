"""BLAS threads for the estimators' small dense linear algebra.

The fits solve ridge systems of a few hundred unknowns (Cholesky), form Gram
matrices of a few thousand rows and step the reservoir one matrix-vector
product at a time.  At these sizes OpenBLAS's threads cost more than they
save on a shared 2-core machine (N = 400: a Cholesky solve 2.6 ms on one
thread, 5.0 ms on two; a four-tank PI-ESN-a fit 0.57 s against 1.2 s), while
from about N = 800 on two threads win.  The limit applies only inside the
estimators' own calls and is restored on exit.
"""

from contextlib import nullcontext

from threadpoolctl import ThreadpoolController

#: Reservoir size from which BLAS keeps all its threads.
THREADED_FROM = 800

_controller = None


def limit_blas(n_reservoir):
    """Context manager: one BLAS thread for reservoirs below ``THREADED_FROM``."""
    global _controller
    if n_reservoir >= THREADED_FROM:
        return nullcontext()
    if _controller is None:
        # Built once: scanning the loaded libraries costs ~0.1 ms per call.
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")
