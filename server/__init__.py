"""The test-campaign server (FastAPI). Built on the emulation core and the worker protocol."""
