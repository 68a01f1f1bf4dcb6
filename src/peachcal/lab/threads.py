"""One BLAS thread for the lab stage's fits.

The lab fits solve thousands of small dense problems (a QR of 3000 x 15, a 10 x 10
normal matrix). A threaded BLAS only adds its start-up to each, and on a busy machine
(the test suite's two workers on two cores, an ensemble beside the fit) its threads wait
for each other: measured here, a 3010 x 15 QR took 0.19 ms on one thread and 1.8 ms on
two while the machine was loaded, numpy's own qr 0.75 ms and 88 ms. :func:`one_blas_thread`
holds the BLAS to one thread for the duration of a call (threadpoolctl, which finds
OpenBLAS, MKL or BLIS wherever numpy and scipy loaded them), and gives the caller's
setting back afterwards.
"""

import functools

from threadpoolctl import threadpool_limits

__all__ = ["one_blas_thread"]


def one_blas_thread(function):
    """Decorate ``function`` to run with the BLAS on one thread."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return function(*args, **kwargs)

    return wrapper
