"""The Python surface for notebooks: ``twin.simulate`` and ``twin.replay``.

Like the command line, this is an entry point: :func:`replay` wires the twin to a recording
through ``bridges`` (imported on call), which the rest of ``twin`` never does.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from .drives import Drive
from .params import ModelKind, Solver, SystemParams
from .results import RecordColumns
from .signals import Estimate, TwinState


def simulate(params: SystemParams | None = None, drive: Drive | None = None,
             duration_s: float = 1.0, *, model: ModelKind = "dynamic", settle_s: float = 0.0,
             sample_rate_hz: float = 10000.0, clearance_m: float | None = None,
             solver: Solver | None = None):
    """Run a drive through the gear-bearing model and sample it on a clock.

    Parameters
    ----------
    params : SystemParams, optional
        The parameter set; default :func:`twin.song2025`.
    drive : Drive, optional
        Speed and torques over time; default the set's nominal drive (Eq. 31-32 torques).
    duration_s : float
        Data time kept, after ``settle_s`` of settling from the static equilibrium.
    model : {"dynamic", "classic"}
        The paper's dynamic model (Eq. 28) or the classic one (Eq. 30).
    settle_s : float
        Data time integrated first and discarded.
    sample_rate_hz : float
        Output clock (the accelerometers' rate).
    clearance_m : float, optional
        Bearing clearance instead of the set's.
    solver : Solver, optional
        Numerics (RK4 step, stiffness tables).

    Returns
    -------
    twin.simulation.SimulationResult
        Fields by name (``keys()``, ``units``), e.g. ``result["dte_m"]``; ``to_dict()``,
        ``to_pandas()``.

    Examples
    --------
    >>> import twin
    >>> r = twin.simulate(twin.song2025(), twin.Drive(speed_rpm=1500.0), duration_s=0.02)
    >>> r.units["mesh_force_N"], len(r["t_s"])
    ('N', 200)
    """
    from .model import build_model
    from .parameter_sets import song2025
    from .simulation import simulate as _simulate

    params = song2025() if params is None else params
    drive = Drive.from_params(params) if drive is None else drive
    m = build_model(params, model, solver=solver)
    return _simulate(m, drive, duration_s, settle_s=settle_s, sample_rate_hz=sample_rate_hz,
                     clearance_m=clearance_m)


@dataclass(frozen=True)
class ReplayResult:
    """What the virtual sensor made of a recording."""

    estimates: RecordColumns
    """The filter's estimates (``twin.signals.Estimate`` fields, one row per update)."""
    states: RecordColumns
    """The twin's state outputs (``twin.signals.TwinState`` fields)."""
    summary: object
    """The loop's summary (``twin.loop.LoopSummary``: counts, timing, last outputs)."""


class _Collect:
    """A sink that keeps the twin's states and estimates."""

    def __init__(self) -> None:
        self.states: list[TwinState] = []
        self.estimates: list[Estimate] = []

    def write(self, batch) -> None:
        self.states.extend(batch.states)
        self.estimates.extend(batch.estimates)

    def close(self) -> None:
        pass


def replay(path: str, params: SystemParams | None = None, *, estimator: str = "ukf",
           sensor_corrections: str | None = None, tuning=None) -> ReplayResult:
    """Run the live twin's loop over a recorded drive (an MCAP file), as fast as possible.

    Parameters
    ----------
    path : str
        A recording made by ``twin record`` or ``twin run --mcap``.
    params : SystemParams, optional
        The twin's parameter set; default :func:`twin.song2025`.
    estimator : {"ukf", "none"}
        The UKF virtual sensor, or the open-loop model.
    sensor_corrections : str, optional
        A calibration record (``PARAMS.calibration.json`` of ``twin calibrate``) whose sensor
        corrections (gain, bias, axis turn, delay) are undone on the accelerometer blocks.
    tuning : twin.estimator_tuning.EstimatorTuning, optional
        The UKF virtual sensor's settings (default: ``EstimatorTuning()``).

    Returns
    -------
    ReplayResult
        ``estimates`` and ``states`` as columns (``keys()``, ``to_dict()``, ``to_pandas()``)
        and the loop's ``summary``.

    Examples
    --------
    >>> import twin
    >>> out = twin.replay("recordings/constant_1000rpm_10um.mcap")  # doctest: +SKIP
    >>> out.estimates["bearing_clearance_m"][-1]  # doctest: +SKIP
    """
    from bridges.sources import McapSource  # the entry point wires bridges to the twin

    from .cli.live import make_tracker
    from .loop import LoopConfig, TwinLoop
    from .parameter_sets import song2025
    from .sensor_correction import SensorCorrection

    params = song2025() if params is None else params
    tracker = make_tracker(params, estimator, tuning)
    correction = (None if sensor_corrections is None
                  else SensorCorrection.from_file(sensor_corrections))
    sink = _Collect()
    summary = TwinLoop(tracker, [sink], LoopConfig(),
                       accel_correction=correction).run(McapSource(path))
    return ReplayResult(
        estimates=RecordColumns(sink.estimates, tuple(f.name for f in fields(Estimate))),
        states=RecordColumns(sink.states, tuple(f.name for f in fields(TwinState))),
        summary=summary)


__all__ = ["ReplayResult", "replay", "simulate"]
