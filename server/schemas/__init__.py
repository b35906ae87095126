"""The API's answers: one model per shape a route answers with, which the OpenAPI document
gives as the route's response schema; a module per resource, their common types in
:mod:`server.schemas.base`. The ``*_public`` builders (``server.runs.run_public``,
``server.api.routes.benches.bench_public``, ...) make them.

Every model is an ``Answer``: closed (a key it does not declare is an error where the answer
is made: a field is never dropped on the way out) and strict (no value is converted:
``float`` would turn 0 into 0.0, hence ``Number``), so the JSON is what the builder put in.
Free-form documents (a profile's JSON, a run's summary, loop statistics, capabilities, a
job's result) are ``Document`` fields. Times are ISO 8601 strings (UTC).
"""
