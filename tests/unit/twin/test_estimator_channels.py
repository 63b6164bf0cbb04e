"""A deaf accelerometer channel is left out and taken back (twin/estimator_channels.py)."""

import numpy as np

from twin.estimator_channels import BACK_AFTER_CYCLES, DEAF_AFTER_CYCLES, ChannelWatch

K, N = 100, 5
WM = np.full(N, 1.0 / N)
NOISE_VAR = np.full(4, 0.01)  # 0.1 m/s^2
rng = np.random.default_rng(3)


def _cycle(amplitude=100.0):
    """The points' predictions (N, k, 4) and the measured block that matches them."""
    t = np.arange(K) * 1e-4
    wave = amplitude * np.sin(2 * np.pi * 1500 * t)[None, :, None] * np.ones((N, 1, 4))
    predicted = wave + rng.normal(0, 0.01 * amplitude, wave.shape)
    return predicted, wave[0] + rng.normal(0, 0.1, (K, 4))


def _run(watch, cycles, deaf=(), amplitude=100.0):
    for _ in range(cycles):
        predicted, block = _cycle(amplitude)
        for c in deaf:  # a live sensor that hears nothing: its own noise about an offset
            block[:, c] = 3.0 + rng.normal(0, 0.1, K)
        kept = watch.usable(block, np.ones((K, 4), bool), predicted, WM, NOISE_VAR)
    return kept


def test_a_deaf_channel_is_left_out_after_its_cycles_and_taken_back():
    calls = []
    watch = ChannelWatch(4, on_out=lambda: calls.append(1))
    kept = _run(watch, DEAF_AFTER_CYCLES - 1, deaf=(2,))
    assert kept.all() and not watch.out.any()
    kept = _run(watch, 1, deaf=(2,))
    assert watch.out.tolist() == [False, False, True, False] and calls == [1]
    assert not kept[:, 2].any() and kept[:, [0, 1, 3]].all()
    _run(watch, BACK_AFTER_CYCLES - 1)
    assert watch.out[2]
    assert _run(watch, 1).all() and not watch.out.any()


def test_healthy_weak_or_quiet_channels_stay_in():
    watch = ChannelWatch(4)
    _run(watch, 20)
    assert not watch.out.any()
    # where the model predicts little (standstill), a quiet channel cannot be judged
    _run(watch, 20, deaf=(1,), amplitude=0.5)
    assert not watch.out.any()
    # all deaf at once is the model missing the plant, not four sensors failing
    _run(watch, 20, deaf=(0, 1, 2, 3))
    assert not watch.out.any()
    # three deaf: only one hears, which cannot tell sensors from a model gone wrong
    _run(watch, 20, deaf=(0, 1, 2))
    assert not watch.out.any()
    # a sensor 20 % weak is not deaf
    watch2 = ChannelWatch(4)
    for _ in range(20):
        predicted, block = _cycle()
        block[:, 3] *= 0.8
        watch2.usable(block, np.ones((K, 4), bool), predicted, WM, NOISE_VAR)
    assert not watch2.out.any()
