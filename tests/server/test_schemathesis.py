"""Property-based requests from the OpenAPI schema (schemathesis): no input makes a 5xx, and
every answer fits the schema the document gives for its status."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.core.failures import FailureGroup
from schemathesis.specs.openapi.checks import response_schema_conformance

from server.settings import Settings
from tests.server.conftest import LiveServer, free_port


@pytest.fixture(scope="module")
def schema_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    data = tmp_path_factory.mktemp("schemathesis") / "data"
    server = LiveServer(Settings(data_dir=data, port=free_port())).start()
    r = server.http.post("/api/benches", headers=server.headers("admin"), json={"name": "b1"})
    assert r.status_code == 201
    try:
        yield server
    finally:
        server.stop()


# schemathesis draws from the `random` module inside its strategies; hypothesis deprecates
# that (a warning, made an error by our filterwarnings), which is schemathesis's to change
@pytest.mark.filterwarnings(
    "ignore:Do not use the `random` module inside strategies"
    ":hypothesis.errors.HypothesisDeprecationWarning"
)
def test_no_input_makes_a_server_error(schema_server: LiveServer) -> None:
    """Every operation of the OpenAPI schema, with generated valid and invalid inputs, as
    an admin (so requests get past the role checks and into the endpoints); each answer
    checked against the response schema of its status, where the document has one."""
    schema = schemathesis.openapi.from_url(f"{schema_server.url}/openapi.json")
    failures: list[str] = []
    operations = 0
    for result in schema.get_all_operations():
        operation = result.ok()  # type: ignore[union-attr]
        operations += 1

        @given(case=operation.as_strategy())
        @settings(
            max_examples=15, deadline=None, suppress_health_check=list(HealthCheck), database=None
        )
        def check(case: Any) -> None:
            response = case.call(base_url=schema_server.url, headers=schema_server.headers("admin"))
            if response.status_code >= 500:
                failures.append(
                    f"{case.method} {case.formatted_path}: {response.status_code}"
                    f" {response.text[:300]}"
                )
                return
            try:
                case.validate_response(response, checks=[response_schema_conformance])
            except FailureGroup as group:
                failures.append(
                    f"{case.method} {case.formatted_path}: {response.status_code} does not fit"
                    f" its schema: {'; '.join(str(f)[:300] for f in group.exceptions)}"
                )

        check()
    assert operations >= 30
    assert failures == []
