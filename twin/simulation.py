"""Offline simulation: a drive through the compiled model on a sample clock, and its spectra.

This is what ``twin simulate`` and the paper study run; the live loop uses the same stepper one
segment (sample period) at a time.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from .bearing import static_deflection_m
from .drives import Drive
from .integrate import run_segments
from .layout import (
    ACC_NAMES,
    ACOEF,
    AUX_NAMES,
    BCOEF,
    GX,
    GY,
    N_AUX,
    N_STATE,
    STATE_NAMES,
    make_segments,
)
from .model import Model
from .results import Columns


def segment_table(drive: Drive, t_start_s: float, n: int, dt_s: float,
                  phi0_rad: float) -> tuple[np.ndarray, float]:
    """Segments of one sample period each from ``t_start_s``; also the angle at their end."""
    t = t_start_s + dt_s * np.arange(n + 1)
    w, phi, t_in, t_load = drive.sample(t, phi0_rad)
    segs = make_segments(dt_s, phi[:-1], w[:-1], w[1:], t_in[:-1], t_in[1:], t_load[:-1],
                         t_load[1:])
    return segs, float(phi[-1])


def static_equilibrium(model: Model, input_torque_Nm: float, load_torque_Nm: float,
                       clearance_m: float | None = None, phi_rad: float = 0.0) -> np.ndarray:
    """The state at rest under constant torques: all accelerations zero (a direct force balance).

    Solved in scaled units (0.1 mm, kN) from a guess built from the bearing's static
    deflection, so that the clearance's zero-stiffness band does not stall the solver.

    Parameters
    ----------
    model : Model
        The compiled model (:func:`twin.model.build_model`).
    input_torque_Nm, load_torque_Nm : float
        T_1 and T_2 held constant.
    clearance_m : float, optional
        Bearing clearance instead of the model's.
    phi_rad : float
        Nominal pinion angle (the ball positions depend on it).

    Returns
    -------
    numpy.ndarray
        The state (N_STATE,): displacements and s at rest, rates zero.
    """
    g = model.params.gears
    clearance = model.clearance_m if clearance_m is None else clearance_m
    seg = model.constant_segment(1.0, phi0=phi_rad, speed_rad_s=0.0,
                                 input_torque_Nm=input_torque_Nm, load_torque_Nm=load_torque_Nm)
    # the s equation's static balance: F = a T_1 - b T_2 (twin/model.py)
    f_mesh = model.P[ACOEF] * input_torque_Nm - model.P[BCOEF] * load_torque_Nm
    a0 = g.pressure_angle0_rad
    n = np.array([math.sin(a0), math.cos(a0)])
    grav = np.array([model.P[GX], model.P[GY]])
    load_p = -f_mesh * n + g.mass_pinion_kg * grav
    guess = np.zeros(5)
    if model.kind == "classic":
        guess[:2] = load_p / model.pinion_linear_stiffness_N_per_m
    else:
        brg = dataclasses.replace(model.params.bearing, clearance_m=clearance)
        mag = float(np.hypot(*load_p))
        guess[:2] = static_deflection_m(brg, mag, math.atan2(load_p[1], load_p[0])) * load_p / mag
    sup = model.params.driven_support
    load_g = f_mesh * n + g.mass_gear_kg * grav
    guess[2] = load_g[0] / sup.stiffness_x_N_per_m
    guess[3] = load_g[1] / sup.stiffness_y_N_per_m
    b0 = g.half_backlash0_m
    delta_trans = (guess[0] - guess[2]) * n[0] + (guess[1] - guess[3]) * n[1]
    mesh_deflection = b0 + abs(f_mesh) / model.mean_mesh_stiffness_N_per_m
    guess[4] = np.sign(f_mesh) * mesh_deflection - delta_trans
    length, force = 1e-4, 1e3
    masses = np.array([g.mass_pinion_kg, g.mass_pinion_kg, g.mass_gear_kg, g.mass_gear_kg,
                       g.equivalent_mass_kg])

    def residual(q_scaled: np.ndarray) -> np.ndarray:
        y = np.zeros(N_STATE)
        y[:5] = q_scaled * length
        dy, _ = model.derivative(0.0, y, seg, clearance)
        return dy[5:] * masses / force

    sol = root(residual, guess / length, method="hybr", options={"xtol": 1e-13})
    if not sol.success or np.max(np.abs(residual(sol.x))) > 1e-9:
        raise RuntimeError(f"static equilibrium did not converge: {sol.message}")
    y = np.zeros(N_STATE)
    y[:5] = sol.x * length
    return y


@dataclass
class SimulationResult(Columns):
    """Samples at the end of each sample period (data time ``t_s`` from the drive's start).

    ``keys()`` lists the fields (time, the model's derived outputs, the state and the
    gear-centre accelerations), ``units`` their units; ``result["dte_m"]`` is one field, and
    ``to_dict()`` / ``to_pandas()`` give them all.
    """

    model_kind: str
    speed_rpm: float
    sample_rate_hz: float
    t_s: np.ndarray
    aux: np.ndarray
    state: np.ndarray
    acc: np.ndarray
    wall_s: float
    rk4_steps: int
    simulated_s: float
    """Data time integrated, settling included."""

    def keys(self) -> list[str]:
        return ["t_s", *AUX_NAMES, *STATE_NAMES, *ACC_NAMES]

    def __len__(self) -> int:
        return self.t_s.size

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t_s":
            return self.t_s
        if name in AUX_NAMES:
            return self.aux[:, AUX_NAMES.index(name)]
        if name in ACC_NAMES:
            return self.acc[:, ACC_NAMES.index(name)]
        if name in STATE_NAMES:
            return self.state[:, STATE_NAMES.index(name)]
        raise KeyError(name)

    @property
    def duration_s(self) -> float:
        return self.t_s.size / self.sample_rate_hz

    @property
    def realtime_factor(self) -> float:
        """Data time over wall time of the integration (kept part and settling alike)."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def _check_clock(duration_s: float, settle_s: float, sample_rate_hz: float) -> None:
    """A clear error for a span or a sample rate that is not finite and positive."""
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    if not (settle_s >= 0 and math.isfinite(settle_s)):
        raise ValueError(f"settle_s must be non-negative, got {settle_s!r}")
    if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise ValueError(f"sample_rate_hz must be positive, got {sample_rate_hz!r}")


def _start_state(model: Model, drive: Drive, clearance: float,
                 y0: np.ndarray | None) -> np.ndarray:
    """A copy of ``y0``, or the static equilibrium under the drive's mean torques."""
    if y0 is None:
        return static_equilibrium(model, drive.input_torque_mean_Nm, drive.load_torque_mean_Nm,
                                  clearance)
    return np.array(y0, dtype=np.float64, copy=True)


def _run_chunk(model: Model, y: np.ndarray, segs: np.ndarray, n: int, clearance: float,
               h_max: float, t_end_s: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
    """Integrate ``y`` in place over ``n`` segments; their outputs (aux, state, acc), the RK4
    steps taken and the wall time of the integration."""
    oa = np.empty((n, N_AUX))
    os_ = np.empty((n, N_STATE))
    oc = np.empty((n, 4))
    t0 = time.perf_counter()
    steps = run_segments(y, segs, model.P, model.comp_p, model.comp_g, clearance, h_max,
                         oa, os_, oc)
    wall = time.perf_counter() - t0
    if not np.all(np.isfinite(y)):
        raise FloatingPointError(
            f"the integration diverged at t = {t_end_s:.6f} s "
            f"(try a smaller --max-step; RK4 is stable below about 100 us)"
        )
    return oa, os_, oc, steps, wall


def simulate(model: Model, drive: Drive, duration_s: float, *, settle_s: float = 0.0,
             sample_rate_hz: float = 10000.0, clearance_m: float | None = None,
             max_step_s: float | None = None, y0: np.ndarray | None = None,
             progress: Callable[[float], None] | None = None,
             chunk_s: float = 0.05) -> SimulationResult:
    """Integrate ``settle_s + duration_s`` of the drive; keep the last ``duration_s``.

    Starts from the static equilibrium under the drive's mean torques unless ``y0`` is given.
    :func:`twin.simulate` is the same from a parameter set.

    Parameters
    ----------
    model : Model
        The compiled model.
    drive : Drive
        Speed and torques over data time.
    duration_s, settle_s : float
        Data time kept, after ``settle_s`` integrated and discarded.
    sample_rate_hz : float
        Output clock; each sample period is one input segment.
    clearance_m : float, optional
        Bearing clearance instead of the model's.
    max_step_s : float, optional
        Largest RK4 step instead of ``model.solver.max_step_s``.
    y0 : numpy.ndarray, optional
        Start state instead of the static equilibrium.
    progress : callable, optional
        Called with the fraction done after each chunk of ``chunk_s``.

    Returns
    -------
    SimulationResult
        The samples at the end of each sample period, by field name.

    Raises
    ------
    FloatingPointError
        When the integration diverges (a step too large).
    """
    _check_clock(duration_s, settle_s, sample_rate_hz)
    clearance = model.clearance_m if clearance_m is None else clearance_m
    h_max = model.solver.max_step_s if max_step_s is None else max_step_s
    dt = 1.0 / sample_rate_hz
    n_settle = int(round(settle_s * sample_rate_hz))
    n_keep = int(round(duration_s * sample_rate_hz))
    n_total = n_settle + n_keep
    y = _start_state(model, drive, clearance, y0)
    aux = np.empty((n_keep, N_AUX))
    state = np.empty((n_keep, N_STATE))
    acc = np.empty((n_keep, 4))
    chunk = max(1, int(round(chunk_s * sample_rate_hz)))
    phi = 0.0
    done = 0
    steps = 0
    wall = 0.0
    while done < n_total:
        n = min(chunk, n_total - done)
        segs, phi_end = segment_table(drive, done * dt, n, dt, phi)
        oa, os_, oc, n_steps, chunk_wall = _run_chunk(model, y, segs, n, clearance, h_max,
                                                      (done + n) * dt)
        steps += n_steps
        wall += chunk_wall
        # keep the samples past the settling time
        lo = max(0, n_settle - done)
        if lo < n:
            k0 = done + lo - n_settle
            aux[k0:k0 + n - lo] = oa[lo:]
            state[k0:k0 + n - lo] = os_[lo:]
            acc[k0:k0 + n - lo] = oc[lo:]
        done += n
        phi = phi_end
        if progress is not None:
            progress(done / n_total)
    t = settle_s + dt * np.arange(1, n_keep + 1)
    return SimulationResult(model_kind=model.kind, speed_rpm=drive.speed_rpm,
                              sample_rate_hz=sample_rate_hz, t_s=t, aux=aux, state=state,
                              acc=acc, wall_s=wall, rk4_steps=steps, simulated_s=n_total * dt)


def amplitude_spectrum(x: np.ndarray, sample_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum with a Hann window (amplitudes of sinusoids preserved).

    The mean is removed first; the resolution is sample_rate_hz / len(x).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    w = np.hanning(n)
    spec = np.fft.rfft((x - x.mean()) * w)
    amp = 2.0 * np.abs(spec) / w.sum()
    freqs = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    return freqs, amp


def spectral_peaks(freqs: np.ndarray, amp: np.ndarray, n_peaks: int = 10
                   ) -> list[tuple[float, float]]:
    """The largest local maxima as (frequency, amplitude), largest first.

    Each peak's frequency is refined by parabolic interpolation of the log amplitude; for a
    Hann window the bin-centre amplitude understates an off-bin line by up to 15 %, so the
    amplitude is the interpolated one too.
    """
    if amp.size < 3:
        return []
    inner = (amp[1:-1] > amp[:-2]) & (amp[1:-1] >= amp[2:])
    idx = np.nonzero(inner)[0] + 1
    idx = idx[np.argsort(amp[idx])[::-1][:n_peaks]]
    df = freqs[1] - freqs[0]
    out = []
    for i in idx:
        a, b, c = np.log(amp[i - 1] + 1e-300), np.log(amp[i] + 1e-300), np.log(amp[i + 1] + 1e-300)
        den = a - 2 * b + c
        p = 0.5 * (a - c) / den if den != 0 else 0.0
        out.append((float(freqs[i] + p * df), float(np.exp(b - 0.25 * (a - c) * p))))
    return out
