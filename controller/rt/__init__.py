"""The 500 Hz real-time loop: the control loop and its process, the run's phases, loop
statistics, limits and safety, the run engine (pace fast's rows, the CAN log) and recorder,
``ddtv controller run``. Pacing and scheduling: ``controller.clock``."""
