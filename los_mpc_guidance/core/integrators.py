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


def euler_step_list(f: Callable[[list[float]], list[float]], x: list[float], dt: float) -> list[float]:
    """:func:`euler_step` for a state held as a list of floats (no numpy overhead per step)."""
    return [xi + dt * fi for xi, fi in zip(x, f(x))]


def rk4_step_list(f: Callable[[list[float]], list[float]], x: list[float], dt: float) -> list[float]:
    """:func:`rk4_step` for a state held as a list of floats."""
    k1 = f(x)
    k2 = f([xi + 0.5 * dt * ki for xi, ki in zip(x, k1)])
    k3 = f([xi + 0.5 * dt * ki for xi, ki in zip(x, k2)])
    k4 = f([xi + dt * ki for xi, ki in zip(x, k3)])
    return [xi + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


LIST_STEPPERS: dict[str, Callable[[Callable[[list[float]], list[float]], list[float], float],
                                  list[float]]] = {'euler': euler_step_list, 'rk4': rk4_step_list}
