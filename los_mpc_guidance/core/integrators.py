"""Fixed-step integrators, separate from the models they integrate.

They use only arithmetic on the state, so the same function integrates a numpy array in the
plant and a CasADi expression in the MPC's prediction (the "twin" of the plant's closed loop).
"""

from __future__ import annotations

from typing import Any, Callable

Rhs = Callable[[Any], Any]


def euler_step(f: Rhs, x: Any, dt: float) -> Any:
    """One explicit Euler step ``x + dt f(x)`` (the paper's discretisation, dt = 0.005 s)."""
    return x + dt * f(x)


def rk4_step(f: Rhs, x: Any, dt: float) -> Any:
    """One classical fourth-order Runge-Kutta step."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


STEPPERS: dict[str, Callable[[Rhs, Any, float], Any]] = {'euler': euler_step, 'rk4': rk4_step}
