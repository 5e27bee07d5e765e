"""Small rules the core's parameter dataclasses share: booleans that are booleans, angles.

Each raises :class:`~los_mpc_guidance.errors.ParameterError` naming the parameter, the value and
the rule, like every other parameter check of the package.
"""

from __future__ import annotations

import math

from ..errors import ParameterError

#: one turn, rad: an angle parameter (a course, an initial yaw) lies in [-TURN, TURN]
TURN = 2.0 * math.pi


def require_bool(name: str, value: object) -> None:
    """Raise unless ``value`` is a bool (a string ``"false"`` is truthy in Python: refused)."""
    if not isinstance(value, bool):
        raise ParameterError(
            f'{name} = {value!r} must be a boolean, true or false (got a '
            f'{type(value).__name__}; in YAML write false, not "false")')


def finite_angle(name: str, value: object) -> None:
    """Raise unless ``value`` is a finite number of rad within one turn either way,
    ``[-2 pi, 2 pi]`` (both the [-pi, pi) and the [0, 2 pi) conventions; the angle is wrapped
    to [-pi, pi) where it is used). Far outside, the wrapped value is meaningless: the spacing
    of floats near 1e308 is about 1e292 rad."""
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and abs(value) <= TURN):
        raise ParameterError(
            f'{name} = {value!r} must be a finite angle within one turn either way, '
            f'[-2 pi, 2 pi] = [{-TURN:.6f}, {TURN:.6f}] rad (it is wrapped to [-pi, pi))')
