"""The controller worker: the bench's websocket client of the campaign server. The link and
its reconnects (``session``), the runs it makes (``runs``) from start messages (``start``),
their telemetry outbox (``outbox``) and reads of their run files (``run_file``),
``ddtv controller --server`` (``cli``)."""
