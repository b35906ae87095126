"""The 500 Hz clock: the pacer (absolute deadlines) and real-time scheduling of a thread.

Shared by the control loop (``controller.rt``) and the simulated bench (``controller.hw``);
it depends on neither.
"""
