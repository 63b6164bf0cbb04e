"""The simulated gearbox that stands in for a real one.

A :class:`Plant` integrates the gear-bearing model (Eq. 24-30) with its own hidden true
parameters, more finely than the twin does (RK4 steps of at most 5 us by default against the
twin's 25 us), and publishes what a test rig would: the driving-gear speed and both torques
(Eq. 31-32 plus load steps), gear-centre accelerometers (:mod:`twin.sensors`), and, because it
is a simulation, the true meshing quantities (centre distance Eq. 1, pressure angle Eq. 3,
contact ratio Eq. 11, half backlash Eq. 27, DTE Eq. 25, mesh stiffness Eq. 13) for scoring an
estimator. An estimator tested on it is therefore not fed its own numbers: other parameters,
another step, its own noise, and, with a :class:`~twin.sensors.SensorModel`, sensors that are
not ideal (gain, bias, misalignment, delay, anti-alias filter, ADC, housing mounting; the
continuous-time ones on a fine grid of ``fine_steps`` segments per sample,
:mod:`twin.sensor_chain`). The ideal model (the default) leaves the plant bit for bit as it
was, random draws included.

Clock. Data time starts at ``t0_ns``; drive time (the :class:`~twin.drives.Drive`'s seconds)
is 0 there. Before it, ``settle_s`` of start-up from the static equilibrium under the mean
torques is integrated and discarded (the drive's speed at time 0 held, the angle 0 at the start
of settling). Sample k of the clock is at ``t0_ns + k * accel_period_ns``; the speed, torque
and truth streams are taken on it (their periods must be whole multiples of the
accelerometer's), so all times are exact integers. The accelerometer starts at sample 1: a
block covers (t, t + block], its last row on the speed, torque and truth grid, so that what
the twin says at the end of a block can be held against the truth at that very instant (at
3500 rpm the centre distance moves by micrometres in a tenth of a millisecond).

Order. Samples come merged in data-time order. A block is keyed by its last row: it is
emitted once that sample has been taken and after the speed, torque and truth samples up to
and including it, so a consumer always holds the inputs that cover a block before the block.
At equal times: speed, torque, truth, block.

A call ``samples(D)`` covers data time [t, t + D] for inputs and truth (both ends included on
the first call; later calls continue after the last time emitted) and (t, t + D] for the
accelerometers, so every block ending by t + D is out when the call ends.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Iterator

import numpy as np

from .drives import Drive
from .integrate import run_segments
from .model import (
    A_ALPHA,
    A_B,
    A_DTE,
    A_EPS,
    A_K,
    A_L,
    N_AUX,
    N_STATE,
    SEG_PHI0,
    SEG_TIN0,
    SEG_TIN1,
    SEG_TL0,
    SEG_TL1,
    SEG_W0,
    SEG_W1,
    build_model,
)
from .params import SystemParams
from .sensor_chain import SensorChain, housing_forces
from .sensors import Accelerometer, SensorModel, exact_period_ns
from .signals import SpeedSample, TorqueSample, TruthState
from .simulation import segment_table, static_equilibrium

__all__ = ["Plant"]

RAD_S_TO_RPM = 30.0 / math.pi

# priorities at equal keys: inputs first, then truth, then the block they cover
_P_SPEED, _P_TORQUE, _P_TRUTH, _P_ACCEL = range(4)


def _check_number(name: str, value: object, lo: float, hi: float, lo_open: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise ValueError(f"{name} = {value!r} is out of range: allowed {bracket}{lo:g}, {hi:g}]")
    return float(value)


class Plant:
    """A gearbox with hidden true parameters that produces speed, torque, accelerometer and
    truth samples lazily, in data-time order (see the module docstring).

    ``observer``, if given, is called after each integrated chunk with the sample times (ns),
    the states (n, N_STATE), the derived outputs (n, N_AUX) and the nominal pinion angles (rad)
    at every accelerometer sample instant of the kept data (for views and tests; settling is
    not shown to it).
    """

    def __init__(self, true_params: SystemParams, drive: Drive, *,
                 accel_rate_hz: float = 10000.0, accel_noise_rms_m_per_s2: float = 0.1,
                 block_s: float = 0.01, drive_rate_hz: float = 1000.0,
                 truth_rate_hz: float = 1000.0, seed: int = 0, max_step_s: float = 5e-6,
                 model_kind: str = "dynamic", t0_ns: int = 0, settle_s: float = 0.5,
                 speed_noise_rms_rpm: float = 0.0, torque_noise_rms_Nm: float = 0.0,
                 chunk_s: float = 0.1, sensor_model: SensorModel | None = None,
                 observer: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
                 | None = None) -> None:
        if not isinstance(true_params, SystemParams):
            raise TypeError(f"true_params must be SystemParams, got {type(true_params).__name__}")
        if not isinstance(drive, Drive):
            raise TypeError(f"drive must be a Drive, got {type(drive).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.max_step_s = _check_number("max_step_s", max_step_s, 0.0, 1e-4, lo_open=True)
        self.settle_s = _check_number("settle_s", settle_s, 0.0, 3600.0)
        _check_number("chunk_s", chunk_s, 0.0, 10.0, lo_open=True)
        self.speed_noise_rms_rpm = _check_number("speed_noise_rms_rpm", speed_noise_rms_rpm,
                                                 0.0, 1000.0)
        self.torque_noise_rms_Nm = _check_number("torque_noise_rms_Nm", torque_noise_rms_Nm,
                                                 0.0, 1e4)
        if sensor_model is None:
            sensor_model = SensorModel()
        if not isinstance(sensor_model, SensorModel):
            raise TypeError(f"sensor_model must be a SensorModel, got "
                            f"{type(sensor_model).__name__}")
        self.sensor_model = sensor_model
        seeds = np.random.SeedSequence(int(seed)).spawn(3)  # one stream per sensor
        # blocks cover (t, t + block] so that each ends on the speed, torque and truth grid: the
        # twin's estimate at a block's last row can be scored against the truth at that instant
        probe = Accelerometer(accel_rate_hz, accel_noise_rms_m_per_s2, block_s, seeds[0], t0_ns)
        self.period_ns = probe.period_ns
        self.t0_ns = probe.t0_ns
        self.accelerometer = Accelerometer(
            accel_rate_hz, accel_noise_rms_m_per_s2, block_s, seeds[0],
            self.t0_ns + self.period_ns, adc_lsb_m_per_s2=sensor_model.adc_lsb_m_per_s2,
            adc_range_m_per_s2=sensor_model.adc_range_m_per_s2)
        # the sensor's filter, delay and housing run on a grid of about one RK4 step; the
        # ideal sensor keeps one segment per sample, so its plant is the plant it always was
        self.fine_steps = (max(2, math.ceil(probe.period_ns * 1e-9 / self.max_step_s - 1e-9))
                           if sensor_model.needs_fine_grid else 1)
        self.sensor_chain = SensorChain(sensor_model, probe.rate_hz, self.fine_steps)
        self._rng_speed = np.random.default_rng(seeds[1])
        self._rng_torque = np.random.default_rng(seeds[2])
        self.drive_every = self._stride(drive_rate_hz, "drive_rate_hz")
        self.truth_every = self._stride(truth_rate_hz, "truth_rate_hz")
        self.seed = int(seed)
        self.true_params = true_params
        self.drive = drive
        self.model = build_model(true_params, model_kind)
        self.clearance_m = true_params.bearing.clearance_m
        self._dt_s = self.period_ns * 1e-9
        self._chunk = max(1, int(round(chunk_s / self._dt_s)))
        self._y: np.ndarray | None = None
        self._phi = 0.0
        self._k_int = -1  # last sample index integrated (outputs known)
        self._k_end = 0  # sample index of the end of the data emitted so far
        self._pending: list[tuple[int, int, int, object]] = []  # heap: key, priority, seq
        self._seq = itertools.count()
        self._busy = False
        self.rk4_steps = 0
        self.observer = observer

    def _stride(self, rate_hz: float, name: str) -> int:
        period = exact_period_ns(rate_hz, name)
        if period % self.period_ns:
            raise ValueError(
                f"{name} = {rate_hz!r} Hz: its period ({period} ns) must be a whole multiple "
                f"of the accelerometer period ({self.period_ns} ns)"
            )
        return period // self.period_ns

    # -- what has been produced ----------------------------------------------------------

    @property
    def duration(self) -> float:
        """Data time covered by the samples emitted so far, s."""
        return self._k_end * self._dt_s

    @property
    def simulated_s(self) -> float:
        """Data time integrated so far, settling included, s (up to a chunk ahead of what
        has been emitted: the stream is generated lazily, in chunks of ``chunk_s``)."""
        if self._y is None:
            return 0.0
        return (int(round(self.settle_s / self._dt_s)) + self._k_int) * self._dt_s

    @property
    def t_end_ns(self) -> int:
        """Data time up to which every stream is complete."""
        return self.t0_ns + self._k_end * self.period_ns

    # -- integration ---------------------------------------------------------------------

    def _start(self, progress: Callable[[float], None] | None) -> None:
        """Static equilibrium, then the discarded settling; yields the outputs of sample 0."""
        drive, model = self.drive, self.model
        y = static_equilibrium(model, drive.input_torque_mean_Nm, drive.load_torque_mean_Nm,
                               self.clearance_m)
        n_settle = int(round(self.settle_s / self._dt_s))
        phi = 0.0
        if n_settle == 0:
            segs, _ = segment_table(drive, 0.0, 1, self._dt_s, 0.0)
            dy, aux = model.derivative(0.0, y, segs[0], self.clearance_m)
            self._y, self._phi, self._k_int = y, 0.0, 0
            inputs0 = np.column_stack([segs[:1, [SEG_W0, SEG_TIN0, SEG_TL0]], [0.0]])
            self._emit_outputs(0, aux[None, :], dy[None, 5:9], inputs0)
            self._observe(0, y[None, :], aux[None, :], np.zeros(1))
            return
        done = 0
        while done < n_settle:
            n = min(self._chunk, n_settle - done)
            oa, os_, oc, inputs, phi = self._advance(y, (done - n_settle) * self._dt_s, n, phi,
                                                     done - n_settle + n)
            done += n
            if progress is not None:
                progress(done / n_settle)
        self._y, self._phi, self._k_int = y, phi, 0
        # the last settling segment ends at data time 0: its outputs are sample 0
        self._emit_outputs(0, oa[-1:], oc[-1:], inputs[-1:])
        self._observe(0, os_[-1:], oa[-1:], inputs[-1:, 3])

    def _advance(self, y: np.ndarray, t_start_s: float, n: int, phi0: float, k_last: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Integrate n samples from ``t_start_s`` (``y`` in place) on the fine grid and pass
        them through the sensor chain. Returns, at the n sample instants: the derived outputs,
        the states, the sensor's analogue outputs, the inputs (speed rad/s, T_1, T_2, angle)
        and the angle at the end."""
        m = self.fine_steps
        segs, phi_end = segment_table(self.drive, t_start_s, n * m, self._dt_s / m, phi0)
        oa, os_, oc = self._run(y, segs, k_last)
        phi = np.append(segs[1:, SEG_PHI0], phi_end)  # angles at the segments' ends
        if self.sensor_chain.uses_housing:
            oc = housing_forces(self.model, os_, phi, self.clearance_m)
        acc = self.sensor_chain.process(oc)
        if m > 1:
            oa, os_, segs, phi = oa[m - 1::m], os_[m - 1::m], segs[m - 1::m], phi[m - 1::m]
        inputs = np.column_stack([segs[:, [SEG_W1, SEG_TIN1, SEG_TL1]], phi])
        return oa, os_, acc, inputs, phi_end

    def _run(self, y: np.ndarray, segs: np.ndarray, k_last: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = segs.shape[0]
        oa, os_, oc = np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4))
        m = self.model
        self.rk4_steps += run_segments(y, segs, m.P, m.comp_p, m.comp_g, self.clearance_m,
                                       self.max_step_s, oa, os_, oc)
        if not np.all(np.isfinite(y)):
            raise FloatingPointError(
                f"the plant's integration diverged by data time {k_last * self._dt_s:.6f} s"
            )
        return oa, os_, oc

    def _integrate_to(self, k_hi: int) -> None:
        """Integrate samples k_int+1 .. k_hi and queue what they produce."""
        k0 = self._k_int
        oa, os_, oc, inputs, phi_end = self._advance(self._y, k0 * self._dt_s, k_hi - k0,
                                                     self._phi, k_hi)
        self._phi = phi_end
        self._k_int = k_hi
        self._emit_outputs(k0 + 1, oa, oc, inputs)
        if self.observer is not None:
            self._observe(k0 + 1, os_, oa, inputs[:, 3])

    def _observe(self, k_first: int, state: np.ndarray, aux: np.ndarray,
                 phi: np.ndarray) -> None:
        if self.observer is not None:
            ks = np.arange(k_first, k_first + state.shape[0], dtype=np.int64)
            self.observer(self.t0_ns + ks * self.period_ns, state, aux, phi)

    def _emit_outputs(self, k_first: int, aux: np.ndarray, acc: np.ndarray,
                      inputs: np.ndarray) -> None:
        """Queue the samples of sample indices k_first .. (speed/torque/truth on their grid,
        the accelerations to the sensor, which returns the blocks they complete).
        ``inputs`` rows: speed (rad/s), T_1, T_2 (N m), shaft angle (rad) at each sample."""
        t0, per = self.t0_ns, self.period_ns
        n = aux.shape[0]
        ks = np.arange(k_first, k_first + n)
        for i in np.nonzero(ks % self.drive_every == 0)[0]:
            t_ns = t0 + int(ks[i]) * per
            speed = float(inputs[i, 0]) * RAD_S_TO_RPM
            t_in, t_load = float(inputs[i, 1]), float(inputs[i, 2])
            if self.speed_noise_rms_rpm > 0.0:
                speed += float(self._rng_speed.normal(0.0, self.speed_noise_rms_rpm))
            if self.torque_noise_rms_Nm > 0.0:
                dt_in, dt_load = self._rng_torque.normal(0.0, self.torque_noise_rms_Nm, 2)
                t_in, t_load = t_in + float(dt_in), t_load + float(dt_load)
            # the shaft angle as an encoder would give it: the model's phases depend on it
            self._queue(t_ns, _P_SPEED, SpeedSample(t_ns=t_ns, speed_rpm=speed,
                                                    angle_rad=float(inputs[i, 3])))
            self._queue(t_ns, _P_TORQUE, TorqueSample(t_ns=t_ns, input_torque_Nm=t_in,
                                                      load_torque_Nm=t_load))
        for i in np.nonzero(ks % self.truth_every == 0)[0]:
            t_ns = t0 + int(ks[i]) * per
            a = aux[i]
            self._queue(t_ns, _P_TRUTH, TruthState(
                t_ns=t_ns, center_distance_m=float(a[A_L]),
                bearing_clearance_m=self.clearance_m, pressure_angle_rad=float(a[A_ALPHA]),
                contact_ratio=float(a[A_EPS]), half_backlash_m=float(a[A_B]),
                dte_m=float(a[A_DTE]), mesh_stiffness_N_per_m=float(a[A_K])))
        if k_first == 0:
            acc = acc[1:]  # sample 0 belongs to the block before data time 0
        for block in self.accelerometer.push(acc):
            self._queue(int(block.times_ns()[-1]), _P_ACCEL, block)

    def _queue(self, key_ns: int, priority: int, sample: object) -> None:
        heapq.heappush(self._pending, (key_ns, priority, next(self._seq), sample))

    def _release(self, up_to_ns: int) -> Iterator[object]:
        """Pop the queued samples keyed at or before ``up_to_ns``, in order (one at a time,
        so a consumer that stops early loses nothing it did not receive)."""
        pend = self._pending
        while pend and pend[0][0] <= up_to_ns:
            yield heapq.heappop(pend)[3]

    # -- the stream ----------------------------------------------------------------------

    def samples(self, duration_s: float | None = None,
                progress: Callable[[float], None] | None = None) -> Iterator[object]:
        """The next ``duration_s`` of data (a whole number of accelerometer blocks), or an
        endless stream for None; each call continues where the previous one ended.

        ``progress`` is called with the fraction done (settling included on the first call).
        """
        if duration_s is None:
            n_new = None
        else:
            _check_number("duration_s", duration_s, 0.0, 1e6, lo_open=True)
            nb = self.accelerometer.samples_per_block
            blocks = duration_s / (nb * self._dt_s)
            n_blocks = int(round(blocks))
            if n_blocks < 1 or abs(blocks - n_blocks) > 1e-6:
                raise ValueError(
                    f"duration_s = {duration_s!r} s must be a positive whole number of "
                    f"accelerometer blocks ({nb * self._dt_s:g} s each)"
                )
            n_new = n_blocks * nb
        return self._generate(n_new, progress)

    def _generate(self, n_new: int | None, progress: Callable[[float], None] | None
                  ) -> Iterator[object]:
        if self._busy:
            raise RuntimeError("this plant is already producing samples from another iterator")
        self._busy = True
        try:
            share = 0.0
            k_start = self._k_end
            k_stop = None if n_new is None else k_start + n_new
            if self._y is None:
                if progress is not None and n_new is not None:
                    n_set = int(round(self.settle_s / self._dt_s))
                    share = n_set / (n_set + n_new) if n_set + n_new else 0.0

                    def settle_progress(f: float) -> None:
                        progress(share * f)

                    self._start(settle_progress)
                else:
                    self._start(None)
            while k_stop is None or self._k_int < k_stop:
                # chunks on a fixed grid of sample indices, whatever the calls ask for, so
                # that a stream is the same to the last bit however it is sliced into calls
                k_hi = (self._k_int // self._chunk + 1) * self._chunk
                self._integrate_to(k_hi)
                safe_k = k_hi if k_stop is None else min(k_hi, k_stop)
                yield from self._release(self.t0_ns + safe_k * self.period_ns)
                self._k_end = safe_k
                if progress is not None and k_stop is not None:
                    progress(share + (1.0 - share) * (k_hi - k_start) / (k_stop - k_start))
            if k_stop is not None:
                yield from self._release(self.t0_ns + k_stop * self.period_ns)
                self._k_end = k_stop
        finally:
            self._busy = False
