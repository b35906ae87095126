"""The 500 Hz real-time loop: the control loop and its process, loop statistics, limits and
safety, the run engine and recorder, ``ddtv controller run``. Pacing and scheduling:
``controller.clock``."""
