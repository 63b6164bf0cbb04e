"""What the loop asks of a tracker: advance the model over accelerometer samples, say what it sees.

The loop (``twin/loop.py``) turns merged input streams into segments, one per accelerometer
sample period, and hands each block to a tracker. Two trackers exist: ``OpenLoopTracker`` (the
model alone, driven by speed and torque; no correction) and the UKF virtual sensor of
``twin/estimator.py``. Both implement this protocol, so the loop, replay and the benchmarks do
not care which one runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .integrate import run_segments
from .layout import make_segments
from .model import (
    A_ALPHA,
    A_B,
    A_BETA,
    A_DTE,
    A_EPS,
    A_F,
    A_K,
    A_L,
    N_AUX,
    N_STATE,
    SEG_H,
    SEG_PHI0,
    SEG_TIN0,
    SEG_TL0,
    SEG_W0,
    Model,
)
from .signals import Estimate, TwinState


@dataclass
class TrackerOutput:
    """What a tracker reports for one block of samples."""

    states: list[TwinState] = field(default_factory=list)
    """Derived quantities, decimated to the tracker's state rate."""
    estimate: Estimate | None = None
    """The latest estimate with uncertainties (None for a tracker that estimates nothing)."""


class Tracker(Protocol):
    def process(self, segs: np.ndarray, t_ns: np.ndarray, accel: np.ndarray) -> TrackerOutput:
        """Advance across ``segs`` (n, NSEG): segment i ends at ``t_ns[i]``, where the four
        accelerometer channels read ``accel[i]`` (m/s^2; rows may hold NaN for a missing
        sample, which the tracker must then skip). Returns what it saw."""
        ...

    def reset(self, y0: np.ndarray | None = None) -> None:
        """Start again, forgetting all (a new plant, a new epoch, a diverged state)."""
        ...

    def resume(self, gap_s: float) -> None:
        """Go on after ``gap_s`` of input not seen (a long gap, shed blocks): the fast state
        starts again; what the tracker knows of slow parameters may be kept."""
        ...


def twin_state_from(t_ns: int, aux: np.ndarray, y: np.ndarray, clearance_m: float) -> TwinState:
    """A TwinState from the model's derived outputs and state vector."""
    return TwinState(
        t_ns=int(t_ns),
        center_distance_m=float(aux[A_L]),
        deflection_angle_rad=float(aux[A_BETA]),
        pressure_angle_rad=float(aux[A_ALPHA]),
        contact_ratio=float(aux[A_EPS]),
        half_backlash_m=float(aux[A_B]),
        dte_m=float(aux[A_DTE]),
        mesh_stiffness_N_per_m=float(aux[A_K]),
        mesh_force_N=float(aux[A_F]),
        x_p_m=float(y[0]),
        y_p_m=float(y[1]),
        x_g_m=float(y[2]),
        y_g_m=float(y[3]),
        bearing_clearance_m=float(clearance_m),
    )


def settling_segments(seg: np.ndarray, duration_s: float) -> np.ndarray:
    """Segments of ``seg``'s length holding its initial speed and torques for about
    ``duration_s``, ending at its start angle: a start state run across them carries the
    vibration those inputs excite."""
    h = float(seg[SEG_H])
    n = max(1, int(round(duration_s / h)))
    w, t_in, t_l = float(seg[SEG_W0]), float(seg[SEG_TIN0]), float(seg[SEG_TL0])
    return make_segments(np.full(n, h), seg[SEG_PHI0] - w * h * np.arange(n, 0, -1), w, w,
                         t_in, t_in, t_l, t_l)


class OpenLoopTracker:
    """The model alone: integrates the inputs from a starting state, ignores the sensors."""

    def __init__(self, model: Model, y0: np.ndarray, *, state_every: int = 10,
                 clearance_m: float | None = None, max_step_s: float | None = None) -> None:
        self.model = model
        self.clearance_m = model.clearance_m if clearance_m is None else clearance_m
        self.max_step_s = model.solver.max_step_s if max_step_s is None else max_step_s
        self.state_every = max(1, int(state_every))
        self._y0 = np.array(y0, dtype=np.float64)
        self.y = self._y0.copy()
        self._count = 0

    def reset(self, y0: np.ndarray | None = None) -> None:
        self.y = (self._y0 if y0 is None else np.asarray(y0, dtype=np.float64)).copy()
        self._count = 0

    def resume(self, gap_s: float) -> None:
        self.reset()  # open loop: nothing slow to keep

    def process(self, segs: np.ndarray, t_ns: np.ndarray, accel: np.ndarray) -> TrackerOutput:
        n = segs.shape[0]
        aux = np.empty((n, N_AUX))
        st = np.empty((n, N_STATE))
        acc = np.empty((n, 4))
        m = self.model
        run_segments(self.y, np.ascontiguousarray(segs), m.P, m.comp_p, m.comp_g,
                     self.clearance_m, self.max_step_s, aux, st, acc)
        out = TrackerOutput()
        for i in range(n):
            if self._count % self.state_every == 0:
                out.states.append(twin_state_from(t_ns[i], aux[i], st[i], self.clearance_m))
            self._count += 1
        return out
