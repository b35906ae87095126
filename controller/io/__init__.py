"""File sinks for run data."""
