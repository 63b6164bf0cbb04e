"""The continuous-time part of a :class:`~twin.sensors.SensorModel`, run causally in chunks.

The plant hands over the true accelerations (or, for housing-mounted sensors, the support
forces) on its fine time grid, ``steps_per_sample`` points per sample period ending on each
sample instant; :class:`SensorChain` returns the sensor's analogue output at the sample
instants, before noise and ADC (:class:`~twin.sensors.Accelerometer` adds those):

1. housing (optional): a_h = s^2 / (m s^2 + c s + k) F per axis, bilinear on the fine grid;
2. anti-alias low-pass: a Butterworth of the given order and -3 dB cut-off, designed for the
   fine grid (bilinear with pre-warping, so the gain at the cut-off is exactly -3 dB);
3. delay tau: linear interpolation on the fine grid at t_k - tau (any fraction of a sample;
   before the first point the first value is held);
4. axis misalignment, gain and bias on the samples.

All filter states carry over from chunk to chunk and start in the steady state of the first
input, so a stream is the same however it is cut. The ideal model returns its input unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import signal

from .bearing import ball_bearing_force_cs
from .model import (
    BCOS,
    BSIN,
    CAGE,
    CLASSIC,
    CXG,
    CXP,
    CYG,
    CYP,
    KB,
    KIND,
    KXG,
    KXPL,
    KYG,
    KYPL,
    NB,
    Model,
)
from .sensors import SensorModel

__all__ = ["SensorChain", "housing_forces"]


@njit(cache=True, error_model="numpy")
def _housing_forces(states: np.ndarray, phi: np.ndarray, P: np.ndarray,
                    clearance: float, out: np.ndarray) -> None:
    classic = P[KIND] == CLASSIC
    for i in range(states.shape[0]):
        xp, yp, xg, yg = states[i, 0], states[i, 1], states[i, 2], states[i, 3]
        vxp, vyp, vxg, vyg = states[i, 5], states[i, 6], states[i, 7], states[i, 8]
        if classic:
            fbx, fby = -P[KXPL] * xp, -P[KYPL] * yp
        else:
            fbx, fby = ball_bearing_force_cs(xp, yp, clearance, P[KB], int(P[NB]),
                                             P[CAGE] * phi[i], P[BCOS], P[BSIN])
        # the reaction of what the supports put on the shafts (Eq. 28)
        out[i, 0] = -(fbx - P[CXP] * vxp)
        out[i, 1] = -(fby - P[CYP] * vyp)
        out[i, 2] = P[KXG] * xg + P[CXG] * vxg
        out[i, 3] = P[KYG] * yg + P[CYG] * vyg


def housing_forces(model: Model, states: np.ndarray, phi_rad: np.ndarray,
                   clearance_m: float) -> np.ndarray:
    """Forces (n, 4) the pinion and gear shafts put on their housings, x and y (N)."""
    out = np.empty((states.shape[0], 4))
    _housing_forces(np.ascontiguousarray(states), np.ascontiguousarray(phi_rad), model.P,
                    float(clearance_m), out)
    return out


def rotation_matrix(misalignment_deg: tuple[float, float]) -> np.ndarray:
    """4 x 4 block matrix that reads a true (x, y) pair in axes turned by theta."""
    r = np.zeros((4, 4))
    for j, deg in enumerate(misalignment_deg):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        r[2 * j:2 * j + 2, 2 * j:2 * j + 2] = [[c, s], [-s, c]]
    return r


class SensorChain:
    """Stateful, causal sensor front end (see the module docstring)."""

    def __init__(self, model: SensorModel, sample_rate_hz: float,
                 steps_per_sample: int = 1) -> None:
        if not isinstance(model, SensorModel):
            raise TypeError(f"sensor model must be a SensorModel, got {type(model).__name__}")
        if model.needs_fine_grid and steps_per_sample < 2:
            raise ValueError("a low-pass, delay or housing needs a fine grid "
                             "(steps_per_sample >= 2)")
        self.model = model
        self.m = int(steps_per_sample)
        self.fine_rate_hz = sample_rate_hz * self.m
        self.ideal = model.is_ideal
        self._sos = None
        if model.lowpass_cutoff_hz is not None:
            if model.lowpass_cutoff_hz >= 0.45 * self.fine_rate_hz:
                raise ValueError(f"lowpass_cutoff_hz {model.lowpass_cutoff_hz:g} is not below "
                                 f"0.45 x the plant's fine rate ({self.fine_rate_hz:g} Hz)")
            self._sos = signal.butter(model.lowpass_order, model.lowpass_cutoff_hz,
                                      fs=self.fine_rate_hz, output="sos")
        self._housing = None
        if model.housing is not None:
            h = model.housing
            num = [1.0 / h.mass_kg, 0.0, 0.0]
            den = [1.0, h.damping_N_s_per_m / h.mass_kg, h.stiffness_N_per_m / h.mass_kg]
            b, a, _ = signal.cont2discrete((num, den), 1.0 / self.fine_rate_hz, "bilinear")
            self._housing = (np.ravel(b), np.ravel(a))
        self._delay_fine = model.delay_s * self.fine_rate_hz
        self._rot = rotation_matrix(model.misalignment_deg)
        self._gain = np.asarray(model.gain)
        self._bias = np.asarray(model.bias_m_per_s2)
        self._zi_housing = None
        self._zi_lowpass = None
        self._tail: np.ndarray | None = None  # the last fine points, for the delay
        self._n_seen = 0  # fine points processed so far

    @property
    def uses_housing(self) -> bool:
        return self._housing is not None

    def process(self, fine: np.ndarray) -> np.ndarray:
        """Fine-grid input (n m, 4): accelerations, or housing forces with a housing; returns
        the outputs at the n sample instants (the fine points m-1, 2m-1, ...)."""
        fine = np.asarray(fine, dtype=np.float64)
        if self.ideal:
            return fine if self.m == 1 else fine[self.m - 1::self.m]
        if fine.shape[0] % self.m:
            raise ValueError(f"{fine.shape[0]} fine points are not whole samples of {self.m}")
        x = fine
        if self._housing is not None:
            b, a = self._housing
            if self._zi_housing is None:
                self._zi_housing = signal.lfilter_zi(b, a)[:, None] * x[0][None, :]
            x, self._zi_housing = signal.lfilter(b, a, x, axis=0, zi=self._zi_housing)
        if self._sos is not None:
            if self._zi_lowpass is None:
                self._zi_lowpass = signal.sosfilt_zi(self._sos)[:, :, None] * x[0][None, None]
            x, self._zi_lowpass = signal.sosfilt(self._sos, x, axis=0, zi=self._zi_lowpass)
        x = self._delayed(x)
        return (x @ self._rot.T) * self._gain + self._bias

    def _delayed(self, x: np.ndarray) -> np.ndarray:
        m, n = self.m, x.shape[0]
        if self._delay_fine == 0.0:
            self._n_seen += n
            return x[m - 1::m]
        if self._tail is None:
            self._tail = x[:1].copy()  # the first value, held before the start
            self._n_seen = 0
            hist_start = -1
        else:
            hist_start = self._n_seen - self._tail.shape[0]
        hist = np.concatenate([self._tail, x])
        targets = self._n_seen + m - 1 + m * np.arange(n // m) - self._delay_fine
        local = np.maximum(targets - hist_start, 0.0)
        i0 = np.minimum(np.floor(local).astype(np.int64), hist.shape[0] - 2)
        mu = (local - i0)[:, None]
        out = (1.0 - mu) * hist[i0] + mu * hist[i0 + 1]
        self._n_seen += n
        keep = min(hist.shape[0], int(math.ceil(self._delay_fine)) + 2)
        self._tail = hist[-keep:].copy()
        return out
