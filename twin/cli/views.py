"""The Rerun views drawn from the model: the 2D gear view (``twin record``, ``twin simulate``
and the live twin) and the live twin's running spectrum of its accelerometers.

Both gears drawn from their real tooth outlines (twin.geometry), at their moving centres and
rotation angles, with the line of action at the operating pressure angle; the centre
displacements are drawn magnified so that micrometres show.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from twin.geometry import gear_outline_xy
from twin.signals import AccelBlock, SpeedSample, TwinState
from twin.simulation import amplitude_spectrum

VIEW_RATE_HZ = 10.0
"""Frames of the gear view per second of data time (record, simulate)."""
LIVE_VIEW_RATE_HZ = 5.0
"""Frames of the live twin's gear view per second of data time."""
LIVE_SPECTRUM_RATE_HZ = 2.0
"""Running spectra of the live twin's accelerometers per second of data time."""
SPECTRUM_WINDOW = 2048
"""Samples per running spectrum (0.2 s, 4.9 Hz resolution at 10 kHz)."""
VIEW_MAGNIFICATION = 50.0
"""Centre displacements are drawn this many times larger."""
OUTLINE_POINTS = 1000
"""At most this many points per drawn outline (every frame carries both outlines)."""


@dataclass(frozen=True)
class GearFrame:
    t_ns: int
    q: np.ndarray
    """x_p, y_p, x_g, y_g (m) and the mesh-line coordinate s (m)."""
    phi_rad: float
    """Nominal pinion angle."""
    alpha_rad: float
    beta_rad: float


@lru_cache(maxsize=8)
def _outline(gears, which: str) -> np.ndarray:
    """The gear's outline, thinned to at most OUTLINE_POINTS points (computed once)."""
    xy = gear_outline_xy(gears, which)
    step = max(1, math.ceil(len(xy) / OUTLINE_POINTS))
    return np.ascontiguousarray(xy[::step])


def log_gear_frames(log, frames: list[GearFrame], params, a_coef: float, b_coef: float) -> None:
    """Log the frames with ``RerunLogger.log_gear_view``; ``a_coef``, ``b_coef`` turn s into
    the vibration angles (twin/model.py: theta_p = a s, theta_g = b s)."""
    g = params.gears
    outline_p = _outline(g, "pinion")
    outline_g = _outline(g, "gear")
    z_p, z_g = g.teeth_pinion, g.teeth_gear
    # a tooth space of the gear faces the pinion's tooth 0 (on +x) at angle 0
    gear_offset = math.pi / z_g if z_g % 2 == 0 else 0.0
    r_bp, r_bg = g.base_radius_m("pinion"), g.base_radius_m("gear")
    l0 = g.center_distance0_m
    m = VIEW_MAGNIFICATION
    for f in frames:
        x_p, y_p, x_g, y_g, s = f.q
        o_p = np.array([m * x_p, m * y_p])
        o_g = np.array([l0 + m * x_g, m * y_g])
        gam = f.alpha_rad - f.beta_rad  # line of action at the operating pressure angle
        tang = np.array([math.cos(gam), -math.sin(gam)])
        loa = np.vstack([o_p + r_bp * tang, o_g - r_bg * tang])
        theta_p = f.phi_rad + a_coef * s
        theta_g = -(f.phi_rad * z_p / z_g + b_coef * s) + gear_offset
        log.log_gear_view(f.t_ns, outline_p, outline_g, o_p, o_g, theta_p, theta_g, loa)


class LiveViews:
    """A sink beside the live twin's Rerun sink: the gear view and running spectra of the
    accelerometers, from what the loop outputs, at low rates of data time.

    The gear view takes each frame from a twin state (centres, pressure and deflection
    angles) and the pinion's nominal angle from the speed samples (``angle_rad`` when sent,
    else the trapezoid of the speed from data time 0, as the loop does). The vibration angle
    is drawn from the DTE, s ~ dte + (r_bp + r_bg) beta (the tooth error left out: it is
    micro-radians, invisible at this scale). Each spectrum is a Hann-windowed FFT of the last
    SPECTRUM_WINDOW samples of every channel.

    The work runs on a thread of its own: ``write`` only queues the batch, so the loop never
    waits for an FFT or for Rerun. A full queue (the thread fell far behind) drops batches,
    counted in :attr:`dropped`. Close it before the Rerun sink that owns the logger.
    """

    def __init__(self, logger, params, a_coef: float, b_coef: float, *,
                 view_rate_hz: float = LIVE_VIEW_RATE_HZ,
                 spectrum_rate_hz: float = LIVE_SPECTRUM_RATE_HZ,
                 spectrum_window: int = SPECTRUM_WINDOW) -> None:
        self.logger = logger
        self.params = params
        self.a_coef, self.b_coef = float(a_coef), float(b_coef)
        self.view_period_ns = int(round(1e9 / view_rate_hz))
        self.spectrum_period_ns = int(round(1e9 / spectrum_rate_hz))
        self.window = int(spectrum_window)
        g = params.gears
        self._rsum = g.base_radius_m("pinion") + g.base_radius_m("gear")
        self._speed: tuple[int, float, float] | None = None  # (t_ns, angle_rad, w_rad_s)
        self._blocks: deque[AccelBlock] = deque()
        self._rows = 0
        self._last_view_ns: int | None = None
        self._last_spectrum_ns: int | None = None
        self.frames = 0
        self.spectra = 0
        self.dropped = 0
        self._q: queue.Queue = queue.Queue(maxsize=1000)
        self._thread = threading.Thread(target=self._work, name="twin-live-views", daemon=True)
        self._thread.start()

    # -- nominal angle --------------------------------------------------------------------

    def _on_speed(self, s: SpeedSample) -> None:
        w = s.speed_rpm * math.pi / 30.0
        if s.angle_rad is not None:
            phi = s.angle_rad
        elif self._speed is None:
            phi = w * s.t_ns * 1e-9  # the speed held back to data time 0, as the loop does
        else:
            t0, phi0, w0 = self._speed
            phi = phi0 + 0.5 * (w0 + w) * (s.t_ns - t0) * 1e-9
        self._speed = (s.t_ns, phi, w)

    def _angle_at(self, t_ns: int) -> float | None:
        if self._speed is None:
            return None
        t0, phi0, w0 = self._speed
        return phi0 + w0 * (t_ns - t0) * 1e-9

    # -- the sink -------------------------------------------------------------------------

    def write(self, batch) -> None:
        try:
            self._q.put_nowait(batch)  # the loop makes a new batch for every write
        except queue.Full:
            self.dropped += 1

    def close(self, timeout_s: float = 10.0) -> None:
        """Draw what is queued, then stop the thread (the logger stays open)."""
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join(timeout_s)

    def _work(self) -> None:
        while (batch := self._q.get()) is not None:
            try:
                self.process(batch)
            except Exception:  # noqa: BLE001 - a view must never take the twin down
                logging.getLogger("twin.views").exception("live view failed; continuing")

    def process(self, batch) -> None:
        """Update the views from one output batch (on the calling thread)."""
        for s in batch.inputs:
            if isinstance(s, SpeedSample):
                self._on_speed(s)
            elif isinstance(s, AccelBlock):
                self._on_block(s)
        for st in batch.states:
            self._on_state(st)

    def _due(self, last: int | None, t_ns: int, period_ns: int) -> bool:
        return last is None or t_ns < last or t_ns - last >= period_ns

    def _on_state(self, st: TwinState) -> None:
        if not self._due(self._last_view_ns, st.t_ns, self.view_period_ns):
            return
        phi = self._angle_at(st.t_ns)
        if phi is None:
            return
        self._last_view_ns = st.t_ns
        s = st.dte_m + self._rsum * st.deflection_angle_rad
        q = np.array([st.x_p_m, st.y_p_m, st.x_g_m, st.y_g_m, s])
        frame = GearFrame(st.t_ns, q, phi, st.pressure_angle_rad, st.deflection_angle_rad)
        log_gear_frames(self.logger, [frame], self.params, self.a_coef, self.b_coef)
        self.frames += 1

    def _on_block(self, b: AccelBlock) -> None:
        last = self._blocks[-1] if self._blocks else None
        if last is not None and (b.rate_hz != last.rate_hz or b.channels != last.channels
                                 or b.t0_ns != last.t_end_ns):
            self._blocks.clear()  # a gap or a new layout: start the window again
            self._rows = 0
        self._blocks.append(b)
        self._rows += b.n_samples
        while self._blocks and self._rows - self._blocks[0].n_samples >= self.window:
            self._rows -= self._blocks.popleft().n_samples
        t_end = b.t_end_ns
        if self._rows >= self.window and self._due(self._last_spectrum_ns, t_end,
                                                   self.spectrum_period_ns):
            self._last_spectrum_ns = t_end
            x = np.concatenate([blk.samples for blk in self._blocks])[-self.window:]
            amps = {}
            freqs = None
            for j, ch in enumerate(b.channels):
                freqs, amps[ch] = amplitude_spectrum(x[:, j], b.rate_hz)
            self.logger.log_spectra(t_end, freqs, amps)
            self.spectra += 1
