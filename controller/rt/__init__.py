"""The 500 Hz real-time loop: pacing, scheduling, loop statistics."""
