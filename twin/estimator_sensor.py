"""The accelerometers' own uncertain parameters in the UKF (``twin.estimator``): a common
gain and the turn of each gear's x-y pair, applied to every sigma point's predicted samples.

The model predicts the gear centres' accelerations a; a sensor reads g R(theta) a, with
R = [[c, s], [-s, c]] per pair (the plant's sensor model, ``twin.sensor_chain``). Whatever
``twin.sensor_correction`` has already undone (a calibration), these states carry what is
left. The gain is carried as ln g (nominal 0: g = 1), each turn as its angle in radians
(nominal 0). A turn mixes the large y acceleration into x, a pattern no physical parameter
makes: 2 and 3 degree turns are found to 0.01 degree at 3500 rpm, and at 1000 rpm the
clearance is unmoved (``bench/bench_estimator.py``). The gain is off by default
(``EstimatorTuning.sensor_gain``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)

SENSOR_PARAMETERS = ("sensor_gain", "sensor_turn_pinion", "sensor_turn_gear")
ANGLE_PARAMETERS = ("sensor_turn_pinion", "sensor_turn_gear")
"""Carried as the angle itself (rad), not as a logarithm."""
PAIR_COLUMN = {"sensor_turn_pinion": 0, "sensor_turn_gear": 2}
"""First channel (a_x) of each turned pair in (a_xp, a_yp, a_xg, a_yg)."""
MAX_TURN_RAD = 0.5
"""Bound of the turn seen by the prediction (a sigma point far in the tail)."""


def apply_sensor_states(acc: np.ndarray, sigmas: np.ndarray, index: dict[str, int],
                        ln_bound: float) -> None:
    """Each point's predicted samples ``acc`` (N, k, 4) as its sensors read them, in place:
    the turns of the pairs, then the gain (``index``: the states' columns in ``sigmas``)."""
    cols = np.array([index.get(name, -1) for name in (*PAIR_COLUMN, "sensor_gain")])
    if (cols >= 0).any():
        _turn_and_gain(acc, sigmas, cols, ln_bound)


@njit(cache=True, error_model="numpy")
def _turn_and_gain(acc: np.ndarray, sigmas: np.ndarray, cols: np.ndarray,
                   ln_bound: float) -> None:
    """``apply_sensor_states`` compiled: ``cols`` holds the state columns of the pinion's
    turn, the gear's turn and the gain (-1: not in the state)."""
    for n in range(acc.shape[0]):
        for pair in range(2):
            i = cols[pair]
            if i < 0:
                continue
            th = min(max(sigmas[n, i], -MAX_TURN_RAD), MAX_TURN_RAD)
            c, s = math.cos(th), math.sin(th)
            j = 2 * pair
            for t in range(acc.shape[1]):
                x, y = acc[n, t, j], acc[n, t, j + 1]
                acc[n, t, j] = c * x + s * y
                acc[n, t, j + 1] = c * y - s * x
        if cols[2] >= 0:
            g = math.exp(min(max(sigmas[n, cols[2]], -ln_bound), ln_bound))
            for t in range(acc.shape[1]):
                for ch in range(acc.shape[2]):
                    acc[n, t, ch] *= g
