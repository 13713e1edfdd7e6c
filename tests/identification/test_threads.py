"""Identification holds BLAS to one thread for the call, and gives the setting back after."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from sotseq.threads import single_blas_thread


def _blas_threads() -> list[int]:
    return [entry["num_threads"] for entry in threadpool_info() if entry["user_api"] == "blas"]


def test_the_limit_holds_inside_and_is_restored_after() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        seen: list[list[int]] = []
        single_blas_thread(lambda: seen.append(_blas_threads()))()
        assert seen and seen[0] and all(n == 1 for n in seen[0])
        assert all(n == 2 for n in _blas_threads())


def test_an_exception_still_restores_the_setting() -> None:
    def fails() -> None:
        raise ValueError("inside")

    with threadpool_limits(limits=2, user_api="blas"):
        with pytest.raises(ValueError, match="inside"):
            single_blas_thread(fails)()
        assert all(n == 2 for n in _blas_threads())
