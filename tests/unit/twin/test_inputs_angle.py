"""The shaft angle of the segments against the speed stream's own angles (closed form: a
constant speed turns the shaft by w t)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.inputs import DriveInputs
from twin.layout import SEG_PHI0
from twin.signals import SpeedSample, TorqueSample

RPM = 3500.0
W = RPM * 2.0 * math.pi / 60.0
ANGLE0 = 183.25957145941175


def _inputs() -> DriveInputs:
    inputs = DriveInputs()
    for k in range(20):
        t_ns = k * 1_000_000
        inputs.add(SpeedSample(t_ns, RPM, ANGLE0 + W * t_ns * 1e-9))
        inputs.add(TorqueSample(t_ns, 20.0, 40.0))
    return inputs


@pytest.mark.parametrize("t_start_ns", [0, -100_000, -37_000, 250_000])
def test_the_angle_follows_the_stream_from_the_first_block_on(t_start_ns):
    """A first block that starts before the first speed sample (one re-stamped for a sensor
    delay) takes its angle from that sample, held back along the speed: not 0, which put the
    twin's teeth 183 rad off the plant's for a whole block."""
    inputs = _inputs()
    times = t_start_ns + 100_000 * np.arange(1, 101, dtype=np.int64)
    segs = inputs.segments(t_start_ns, times)
    expected = ANGLE0 + W * np.concatenate([[t_start_ns], times[:-1]]) * 1e-9
    np.testing.assert_allclose(segs[:, SEG_PHI0], expected, rtol=0, atol=1e-9)
    later = inputs.segments(int(times[-1]), times + 10_000_000)
    assert later[0, SEG_PHI0] == pytest.approx(ANGLE0 + W * times[-1] * 1e-9, abs=1e-9)
