"""DDTV Bench: dynamic load emulation for dual-motor electric-drive tracked vehicles.

The emulation core (``controller.physics``, ``controller.control``, ``controller.analysis``)
is pure: no clock, bus, file or database. I/O lives at the edges (``controller.data`` for
files, ``controller.cli`` for the command line). The layers, and what may import what:
README, "Layout"; checked by ``lint-imports`` (pyproject.toml, ``[tool.importlinter]``).
"""

__version__ = "0.1.0"
