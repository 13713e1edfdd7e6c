"""Schemathesis against the service's own OpenAPI document, over real HTTP.

Every operation gets generated requests, valid (positive) and invalid (negative) bodies, paths,
queries and headers; the service must never answer ≥ 500, whatever it is sent. At least 500
cases run in all. (Hypothesis drives schemathesis's strategies directly: its pytest plugin
does not run under pytest 9.)
"""

from __future__ import annotations

import pytest
import schemathesis
from conftest import API_KEY
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable

CASES_PER_MODE = 60  # per operation and mode; operations without parameters give fewer


@pytest.mark.slow
def test_no_server_errors(service):
    url, _ = service
    schema = schemathesis.openapi.from_url(f"{url}/openapi.json")
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 9
    cases: list[tuple[str, int]] = []

    def fuzz(operation, mode) -> None:
        @settings(
            max_examples=CASES_PER_MODE,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
            database=None,
        )
        @given(case=operation.as_strategy(generation_mode=mode))
        def call(case):
            # with the key, so train and delete bodies get past authentication to validation
            response = case.call(base_url=url, timeout=60, headers={"X-API-Key": API_KEY})
            cases.append((operation.label, response.status_code))
            assert response.status_code < 500, (case.path, case.body, response.text[:300])

        try:
            call()
        except Unsatisfiable:  # nothing to make invalid (GET /health has no parameters)
            assert mode is schemathesis.GenerationMode.NEGATIVE, operation.label

    for operation in operations:
        for mode in (schemathesis.GenerationMode.POSITIVE, schemathesis.GenerationMode.NEGATIVE):
            fuzz(operation, mode)
    errors = [c for c in cases if c[1] >= 500]
    statuses = sorted({status for _, status in cases})
    print(f"\nschemathesis: {len(cases)} cases, statuses {statuses}, {len(errors)} ≥ 500")
    assert len(cases) >= 500
    assert not errors
