"""Scale properties (hypothesis): quantisation error, register limits, wrap, the batch ScaleSet."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.sensors import SensorSuite
from bench.sensors.scale import Scale, ScaleSet

SCALES = SensorSuite().scales
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(SCALES)), x=finite)
def test_counts_stay_in_the_register_and_round_to_the_nearest(name, x):
    sc = SCALES[name]
    c = int(sc.to_counts(x))
    assert sc.lo <= c <= sc.hi
    lo, hi = sc.si_range
    if not sc.wrap and lo <= x <= hi:
        assert abs(sc.to_si(c) - x) <= abs(sc.lsb) / 2 * (1 + 1e-9)
    if not sc.wrap and x > hi + abs(sc.lsb):
        assert c == (sc.hi if sc.lsb > 0 else sc.lo)


@settings(max_examples=200, deadline=None)
@given(k=st.integers(min_value=-(2**40), max_value=2**40))
def test_wrapping_register_is_twos_complement(k):
    sc = Scale.signed(32, 0.5, "rad", wrap=True)
    c = int(sc.to_counts(k * 0.5))
    assert -(2**31) <= c < 2**31 and (c - k) % 2**32 == 0
    assert int(sc.limit(c + 2**32)) == c


@settings(max_examples=100, deadline=None)
@given(rows=st.lists(st.lists(finite, min_size=len(SCALES), max_size=len(SCALES)),
                     min_size=1, max_size=5))
def test_scaleset_equals_the_scales_one_by_one(rows):
    x = np.array(rows)
    names = list(SCALES)
    mat = ScaleSet(SCALES).quantise(x)
    for i, n in enumerate(names):
        assert np.array_equal(mat[:, i], SCALES[n].to_counts(x[:, i]))


def test_non_finite_values_are_refused_by_name():
    import pytest

    with pytest.raises(ValueError, match="pot_adc: non-finite"):
        SCALES["pot_adc"].to_counts([0.0, np.nan], "pot_adc")
    x = np.zeros((1, len(SCALES)))
    x[0, list(SCALES).index("imu2_az")] = np.inf
    with pytest.raises(ValueError, match="imu2_az: non-finite"):
        ScaleSet(SCALES).quantise(x)
