"""Tests of the report writers (server.reports)."""
