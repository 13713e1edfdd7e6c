"""BLAS held to one thread while the library's numerics run.

Identification works on many small matrices (``(T, nv, nv)`` stacks of 38 × 38, batched
eigendecompositions of 32 × 32): OpenBLAS's threads cost more than they gain there, and when
anything else runs on the machine they wait for each other (measured on this 2-core machine
with another process busy: ``identify_stack`` on the 5 s scale motion took 0.60 s with
OpenBLAS's default two threads, 0.22 s with one; ``benchmarks/identification.py``). One thread
per identification also lets concurrent identifications (service requests, batch workers)
use one core each. The limit is scoped to the call and restored after it
(``threadpoolctl``; the controller is built once, at the first call, when numpy's and scipy's
BLAS are both loaded).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")

_controller: Any = None


def single_blas_thread(function: Callable[P, R]) -> Callable[P, R]:
    """Run ``function`` with the BLAS libraries the process has loaded held to one thread."""

    @functools.wraps(function)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        global _controller
        if _controller is None:
            from threadpoolctl import ThreadpoolController

            _controller = ThreadpoolController()
        with _controller.limit(limits=1, user_api="blas"):
            return function(*args, **kwargs)

    return wrapper
