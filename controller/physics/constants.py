"""Physical constants used across the model."""

GRAVITY_M_S2 = 9.81
"""Standard gravity used by the paper's reference computations (m/s^2)."""

SIGN_SPEED_M_S = 0.1
"""Speed scale of the smooth sign function sgn(v) ~ tanh(v / SIGN_SPEED_M_S) (m/s).

Rolling resistance opposes motion (docs/physics.md §2.3); a hard sign would chatter at
rest. At 0.1 m/s (0.36 km/h) the regularised term is within 0.1 % of its full value above
0.4 m/s (1.4 km/h); the shared reference simulation uses the same scale.
"""
