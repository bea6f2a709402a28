"""Fixed-step ode3 (Bogacki–Shampine), as Simulink's ode3 and the paper use it.

Only the third-order solution is used (no error estimate, no step control): a fixed 1 ms step.
Each model writes its three stage evaluations itself (``k2`` at ``y + C2·h·k1``, ``k3`` at
``y + C3·h·k2``) and combines them with the weights ``W1..W3`` on scalar states: numba cannot
cache a compiled function that receives another one as an argument (a model that compiles on
every start would cost seconds per node process), and scalar stages avoid allocating arrays
1.8 million times per WLTC cycle.
"""

from __future__ import annotations

C2 = 0.5
"""Second stage at t + h/2, state y + h/2·k1."""
C3 = 0.75
"""Third stage at t + 3h/4, state y + 3h/4·k2."""
W1, W2, W3 = 2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0
"""Weights of the third-order solution."""
