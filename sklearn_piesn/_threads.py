"""BLAS threads for the estimators' small dense linear algebra.

The fits solve ridge systems of a few hundred unknowns (Cholesky), form Gram
matrices of a few thousand rows and step the reservoir one matrix-vector
product at a time.  At these sizes OpenBLAS's threads cost more than they
save on a shared 2-core machine (N = 400: a Cholesky solve 2.6 ms on one
thread, 5.0 ms on two; a four-tank PI-ESN-a fit 0.6 s against 1.2 s), while
from about N = 800 on two threads win.  The limit holds only while an
estimator's ``fit`` or ``predict`` runs and the previous setting is restored
when the last of them returns, also when fits overlap in several threads
(BLAS's thread count is per process, so the outermost call owns it).
"""

import threading
from contextlib import contextmanager

from threadpoolctl import ThreadpoolController

#: Reservoir size from which BLAS keeps all its threads.
THREADED_FROM = 800

_lock = threading.Lock()
_controller = None
_limiter = None
_depth = 0


@contextmanager
def limit_blas(n_reservoir):
    """Context manager: one BLAS thread for reservoirs below ``THREADED_FROM``."""
    global _controller, _limiter, _depth
    if n_reservoir >= THREADED_FROM:
        yield
        return
    with _lock:
        if _depth == 0:
            if _controller is None:
                # Built once: scanning the loaded libraries costs ~0.1 ms.
                _controller = ThreadpoolController()
            _limiter = _controller.limit(limits=1, user_api="blas")
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _limiter.restore_original_limits()
                _limiter = None
