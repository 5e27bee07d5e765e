"""The stamped records' log time read by the short path (no layout.dim, little endian) equals
the field-by-field walk for every layout, byte order and length. No DDS."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance.bag.logtime import _multiarray_first_walk, multiarray_first

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
MULTI = 'std_msgs/msg/Float64MultiArray'


def _cdr(values: list[float], dims: int, little: bool) -> bytes:
    layout = T['std_msgs/msg/MultiArrayLayout'](
        dim=[T['std_msgs/msg/MultiArrayDimension'](label='d' * (k + 1), size=len(values),
                                                   stride=1) for k in range(dims)],
        data_offset=3)
    msg = T[MULTI](layout=layout, data=np.array(values, dtype=np.float64))
    return bytes(TS.serialize_cdr(msg, MULTI, little_endian=little))


@pytest.mark.parametrize('little', [True, False])
@pytest.mark.parametrize('dims', [0, 1, 2])
@pytest.mark.parametrize('n', [0, 1, 2, 5])
def test_short_path_equals_the_walk(little: bool, dims: int, n: int) -> None:
    values = [12.34 + k for k in range(n)]
    data = _cdr(values, dims, little)
    got = multiarray_first(data)
    assert got == _multiarray_first_walk(data)
    assert got == (values[0] if n else None)


def test_truncated_records_give_none_both_ways() -> None:
    data = _cdr([1.5, 2.5, 3.5], 0, True)
    for cut in range(len(data)):
        part = data[:cut]
        assert multiarray_first(part) == _multiarray_first_walk(part), cut
    assert multiarray_first(data[:27]) is None      # element 0 incomplete
