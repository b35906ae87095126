"""Tests of the server database layer."""
