"""Rerun logging of the twin's outputs: columnar batches, a 2D gear view, a blueprint.

All data goes on one timeline, ``data_time``, a duration in exact integer nanoseconds of data
time (``t_ns``). Values stay in SI units (m, rad, N, N/m, m/s^2); the series names say so.

Entity tree (``<source>`` is ``twin``, ``truth`` or ``estimate``)::

    /meshing/center_distance/{twin,truth,estimate,band_lo,band_hi}
    /meshing/{pressure_angle,contact_ratio,half_backlash,mesh_force}/{twin,truth,estimate,band_*}
    /meshing/{tvms,dte,deflection_angle}/{twin,truth}
    /bearing/clearance/{twin,truth,estimate,band_lo,band_hi}
    /centers/{x_p,y_p,x_g,y_g}/{twin}           gear-centre displacements
    /sensors/accel/{a_xp,a_yp,a_xg,a_yg}        decimated to <= 2 kHz
    /drive/speed, /drive/torque/{input,load}
    /filter/{nis,accel_noise_std}, /loop/{realtime_factor,lag_s,accepted,rejected}
    /filter/accel_offset{,_std}/{a_xp,a_yp,a_xg,a_yg}  the offsets the filter learns
    /spectrum/<name>                            bar charts over frequency (Hz)
    /gears/{pinion,gear,centers,names,line_of_action} the 2D view

Each command sends the blueprint of what it logs (:func:`live_blueprint`,
:func:`simulate_blueprint`, :func:`record_blueprint`), so that no panel stays empty.

``band_lo``/``band_hi`` are ``estimate -/+ band_sigma * std`` (default 2 sigma, ~95 %); for
the quantities that cannot be negative and that the filter carries as logarithms
(``LOGNORMAL_FIELDS``), the same quantiles of the lognormal with that mean and std.
"""

from __future__ import annotations

import math
import os
import shutil
import stat
import struct
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from twin import signals as sig

from .rerun_sdk import rr, rrb

__all__ = [
    "TIMELINE",
    "RerunLogger",
    "RrdContents",
    "RrdError",
    "blueprint_views",
    "default_blueprint",
    "entity_for",
    "live_blueprint",
    "optimize_rrd",
    "read_rrd",
    "read_series",
    "record_blueprint",
    "simulate_blueprint",
]

TIMELINE = "data_time"
"""The one timeline: data time as a duration in ns."""

FIELD_GROUPS: dict[str, str] = {
    "center_distance_m": "/meshing/center_distance",
    "deflection_angle_rad": "/meshing/deflection_angle",
    "pressure_angle_rad": "/meshing/pressure_angle",
    "contact_ratio": "/meshing/contact_ratio",
    "half_backlash_m": "/meshing/half_backlash",
    "dte_m": "/meshing/dte",
    "mesh_stiffness_N_per_m": "/meshing/tvms",
    "mesh_force_N": "/meshing/mesh_force",
    "x_p_m": "/centers/x_p",
    "y_p_m": "/centers/y_p",
    "x_g_m": "/centers/x_g",
    "y_g_m": "/centers/y_g",
    "bearing_clearance_m": "/bearing/clearance",
    "hertz_constant_N_per_m1p5": "/bearing/hertz_constant",
    "support_stiffness_N_per_m": "/support/stiffness",
}
"""Quantity field name -> entity group; the source (twin/truth/estimate) is the leaf."""

DIRECT_PATHS: dict[str, str] = {
    "estimate/nis": "/filter/nis",
    "estimate/accel_noise_std_m_per_s2": "/filter/accel_noise_std",
    **{f"estimate/accel_offset_{ch}{part}_m_per_s2": f"/filter/accel_offset{part}/{ch}"
       for ch in sig.ACCEL_CHANNELS for part in ("", "_std")},
    "status/realtime_factor": "/loop/realtime_factor",
    "status/lag_s": "/loop/lag_s",
    "status/accepted": "/loop/accepted",
    "status/rejected": "/loop/rejected",
    "drive/speed_rpm": "/drive/speed",
    "drive/angle_rad": "/drive/shaft_angle",
    "drive/input_torque_Nm": "/drive/torque/input",
    "drive/load_torque_Nm": "/drive/torque/load",
}
"""Names logged at a fixed entity path."""

SOURCES = ("twin", "truth", "estimate")
LOGNORMAL_FIELDS = frozenset({"bearing_clearance_m", "hertz_constant_N_per_m1p5",
                              "support_stiffness_N_per_m"})
"""Estimated as logarithms (twin.estimator), so positive: their band is the lognormal's. The
clearance's prior, 16.5 +- 21.6 um, had a band from -26.7 um up; it is 1.35-73.9 um."""
NOT_PLOTTED = frozenset({"t_ns", "seq"})
"""Fields that are no quantity: the time axis itself, and the wire's sequence numbers (what
they tell, messages lost, is counted in the status). A live plant numbers every message: as
a series, ``drive/seq`` had no entity path and made the sink lose every batch."""
ACCEL_ROOT = "/sensors/accel"
SPECTRUM_ROOT = "/spectrum"
GEARS_ROOT = "/gears"

_COLORS = {
    "twin": (31, 119, 180),
    "truth": (44, 160, 44),
    "estimate": (255, 127, 14),
    "band_lo": (255, 187, 120),
    "band_hi": (255, 187, 120),
}
_ACCEL_COLORS = [(214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194)]
_UNITS = {"_N_per_m": "N/m", "_rad": "rad", "_m": "m", "_N": "N", "_s": "s", "_Nm": "N m"}


def _unit_of(field: str) -> str:
    for suffix in sorted(_UNITS, key=len, reverse=True):
        if field.endswith(suffix):
            return _UNITS[suffix]
    return ""


def _split(name: str) -> tuple[str, str]:
    sep = "/" if "/" in name else "."
    source, _, field = name.partition(sep)
    return source, field


def _std_base(field: str) -> str | None:
    """``center_distance_std_m`` -> ``center_distance_m``; ``contact_ratio_std`` -> base."""
    if "_std" not in field:
        return None
    return field.replace("_std", "", 1)


def entity_for(name: str) -> str:
    """The entity path a :meth:`RerunLogger.log_batch` name is logged under.

    Names are ``<source>/<field>`` (or ``<source>.<field>``) with source ``twin``, ``truth``,
    ``estimate``, ``status``, ``drive`` or ``sensors`` and the field named as in
    :mod:`twin.signals` (``twin/center_distance_m``, ``sensors/a_xp``), or a literal entity
    path starting with ``/``. Standard deviations (``estimate/center_distance_std_m``) have no
    path of their own: they become the ``band_lo``/``band_hi`` series of their quantity.
    """
    if name.startswith("/"):
        return name
    source, field = _split(name)
    key = f"{source}/{field}"
    if key in DIRECT_PATHS:
        return DIRECT_PATHS[key]
    if source == "sensors" or (not field and source in sig.ACCEL_CHANNELS):
        return f"{ACCEL_ROOT}/{field or source}"
    if source in SOURCES and field in FIELD_GROUPS:
        return f"{FIELD_GROUPS[field]}/{source}"
    # a field added to twin.signals later still gets a path: losing it would be worse
    if source == "status" and field:
        return f"/loop/{field}"
    if source == "drive" and field:
        return f"/drive/{field}"
    if source in SOURCES and field:
        return f"/{source}/{field}"
    raise KeyError(
        f"no entity path for {name!r}: use '<source>/<field>' with source in "
        f"{SOURCES + ('status', 'drive', 'sensors')} and a field of twin.signals, "
        "or a literal path starting with '/'"
    )


def band(mean: np.ndarray, std: np.ndarray, k: float, lognormal: bool
         ) -> tuple[np.ndarray, np.ndarray]:
    """mean -/+ k std, or for a ``lognormal`` quantity exp(mu -/+ k s) of the lognormal with
    that mean and std (where the mean is positive)."""
    lo, hi = mean - k * std, mean + k * std
    if lognormal:
        with np.errstate(divide="ignore", invalid="ignore"):
            s2 = np.log1p((std / mean) ** 2)
            mu = np.log(mean) - 0.5 * s2
            ok = (mean > 0.0) & np.isfinite(s2)
            lo = np.where(ok, np.exp(mu - k * np.sqrt(s2)), lo)
            hi = np.where(ok, np.exp(mu + k * np.sqrt(s2)), hi)
    return lo, hi


def _time_column(times_ns: np.ndarray) -> rr.TimeColumn:
    t = np.asarray(times_ns)
    if t.dtype.kind == "m":
        t = t.astype("timedelta64[ns]")
    else:
        if t.dtype.kind not in "iu":
            raise TypeError(f"times_ns must be integer nanoseconds, got dtype {t.dtype}")
        t = t.astype(np.int64).astype("timedelta64[ns]")
    return rr.TimeColumn(TIMELINE, duration=t)


class RerunLogger:
    """Logs the twin's outputs to its own :class:`rerun.RecordingStream`.

    Sinks: an ``.rrd`` file (``rrd_path``) and/or a gRPC server on 127.0.0.1
    (``serve_grpc_port``; viewers connect to :attr:`grpc_url`), both at once if asked. With no
    sink the data would pile up in memory, so that is refused. The default blueprint is sent
    with the recording. Use as a context manager or call :meth:`close`.

    ``write_footer=False`` writes the file without Rerun's footer: with one, the SDK keeps a
    manifest entry (about 0.5 kB) for every chunk in memory until the file is closed, which
    grows without bound in a long run (a live twin sends a chunk per series every frame).
    The file is complete without it; :func:`optimize_rrd` adds it afterwards.
    """

    def __init__(
        self,
        application_id: str = "gear_twin",
        *,
        rrd_path: str | os.PathLike[str] | None = None,
        serve_grpc_port: int | None = None,
        recording_id: str | None = None,
        blueprint: rrb.Blueprint | None = None,
        band_sigma: float = 2.0,
        max_accel_rate_hz: float = 2000.0,
        server_memory_limit: str = "512MiB",
        write_footer: bool = True,
    ) -> None:
        if rrd_path is None and serve_grpc_port is None:
            raise ValueError(
                "RerunLogger needs a sink: give rrd_path and/or serve_grpc_port "
                "(without one, logged data would accumulate in memory)"
            )
        self.band_sigma = float(band_sigma)
        self.max_accel_rate_hz = float(max_accel_rate_hz)
        self.rrd_path = None if rrd_path is None else os.fspath(rrd_path)
        self.write_footer = bool(write_footer)
        self.grpc_url: str | None = None
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        sinks: list = []
        if self.rrd_path is not None:
            sinks.append(rr.FileSink(self.rrd_path, write_footer=self.write_footer))
        if serve_grpc_port is not None:
            server = rr.GrpcServerSink(
                bind_ip="127.0.0.1",
                port=int(serve_grpc_port),
                server_memory_limit=server_memory_limit,
            )
            self.grpc_url = server.uri
            sinks.append(server)
        self.blueprint = blueprint if blueprint is not None else default_blueprint()
        self._rec.set_sinks(*sinks, default_blueprint=self.blueprint)
        self._serving = serve_grpc_port is not None
        self._styled: set[str] = set()
        self._closed = False

    @property
    def recording(self) -> rr.RecordingStream:
        return self._rec

    def set_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Replace the blueprint sent with the recording (a command's own, see
        :func:`live_blueprint`): it becomes the active and the default one."""
        self.blueprint = blueprint
        self._rec.send_blueprint(blueprint, make_active=True, make_default=True)

    # -- context manager ---------------------------------------------------------------------

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def flush(self) -> None:
        self._rec.flush()

    def rotate(self, rrd_path: str | os.PathLike[str]) -> None:
        """Finish the current ``.rrd`` file and go on in a new one (a piece of a split log):
        the blueprint and the series styles are sent again, so the piece stands alone. Only
        for a file-only logger (a gRPC server would be restarted)."""
        if self._serving:
            raise ValueError("cannot rotate the file of a logger that also serves gRPC")
        self._rec.flush()
        self.rrd_path = os.fspath(rrd_path)
        self._rec.set_sinks(rr.FileSink(self.rrd_path, write_footer=self.write_footer),
                            default_blueprint=self.blueprint)
        self._styled.clear()

    def log_text(self, entity_path: str, t_ns: int, text: str) -> None:
        """A text entry (e.g. an epoch's description) at log time ``t_ns``."""
        self._rec.set_time(TIMELINE, duration=np.timedelta64(int(t_ns), "ns"))
        try:
            self._rec.log(entity_path, rr.TextLog(text))
        finally:
            self._rec.reset_time()

    def close(self) -> None:
        """Flush everything to the sinks and close them (stops the gRPC server). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._rec.flush()
        finally:
            self._rec.disconnect()

    # -- styling -----------------------------------------------------------------------------

    def _style(self, entity_path: str, name: str, color: tuple[int, int, int] | None) -> None:
        if entity_path in self._styled:
            return
        self._styled.add(entity_path)
        kwargs: dict = {"names": name}
        if color is not None:
            kwargs["colors"] = [color]
        if entity_path.rsplit("/", 1)[-1].startswith("band_"):
            kwargs["widths"] = 1.0
        self._rec.log(entity_path, rr.SeriesLines(**kwargs), static=True)

    def _style_auto(self, entity_path: str, field: str = "") -> None:
        leaf = entity_path.rsplit("/", 1)[-1]
        color = _COLORS.get(leaf)
        if entity_path.startswith(ACCEL_ROOT + "/") and leaf in sig.ACCEL_CHANNELS:
            color = _ACCEL_COLORS[sig.ACCEL_CHANNELS.index(leaf)]
        unit = _unit_of(field) if field else ""
        if entity_path.startswith(ACCEL_ROOT):
            unit = "m/s^2"
        name = f"{leaf} ({unit})" if unit else leaf
        self._style(entity_path, name, color)

    # -- series ------------------------------------------------------------------------------

    def log_series(
        self,
        entity_path: str,
        times_ns: np.ndarray,
        values: np.ndarray,
        *,
        name: str | None = None,
        color: tuple[int, int, int] | None = None,
    ) -> None:
        """One scalar series: ``values[i]`` at ``times_ns[i]`` (exact ns), via send_columns."""
        t = np.asarray(times_ns)
        v = np.asarray(values, dtype=np.float64)
        if t.shape != v.shape or t.ndim != 1:
            raise ValueError(
                f"times_ns and values must be 1-D of equal length, got {t.shape} and {v.shape}"
            )
        if name is not None or color is not None:
            self._style(entity_path, name or entity_path.rsplit("/", 1)[-1], color)
        else:
            self._style_auto(entity_path)
        if t.size == 0:
            return
        self._rec.send_columns(
            entity_path, indexes=[_time_column(t)], columns=rr.Scalars.columns(scalars=v)
        )

    def log_batch(self, times_ns: np.ndarray, columns: Mapping[str, np.ndarray]) -> list[str]:
        """Many series sharing one time column; names as in :func:`entity_for`.

        ``estimate/<q>_std...`` columns turn into ``band_lo``/``band_hi`` around
        ``estimate/<q>`` (which must then be in the same batch). Returns the entity paths
        written, in order.
        """
        t = np.asarray(times_ns)
        written: list[str] = []
        stds: dict[str, np.ndarray] = {}
        for name, values in columns.items():
            source, field = _split(name) if not name.startswith("/") else ("", "")
            base = _std_base(field) if source == "estimate" else None
            if base is not None and base in FIELD_GROUPS:
                stds[base] = np.asarray(values, dtype=np.float64)
                continue
            path = entity_for(name)
            self._style_auto(path, field)
            self.log_series(path, t, values)
            written.append(path)
        for base, std in stds.items():
            key = next((k for k in (f"estimate/{base}", f"estimate.{base}") if k in columns), None)
            if key is None:
                raise KeyError(f"estimate/{base} must be in the batch with its standard deviation")
            mean = np.asarray(columns[key], dtype=np.float64)
            group = FIELD_GROUPS[base]
            unit = _unit_of(base)
            k = self.band_sigma
            lo, hi = band(mean, std, k, base in LOGNORMAL_FIELDS)
            for leaf, vals in (("band_lo", lo), ("band_hi", hi)):
                path = f"{group}/{leaf}"
                label = f"estimate {'-' if leaf == 'band_lo' else '+'} {k:g} sigma"
                self._style(path, f"{label} ({unit})" if unit else label, _COLORS[leaf])
                self.log_series(path, t, vals)
                written.append(path)
        return written

    def log_samples(self, samples: Iterable[object], time_offset_ns: int = 0) -> list[str]:
        """Log any mix of twin samples, batched per type (one send_columns per series), at
        data time plus ``time_offset_ns`` (an epoch's offset, see :mod:`bridges.epochs`).

        TwinState -> ``twin/...``, TruthState -> ``truth/...``, Estimate -> ``estimate/...``
        (with bands), Status -> ``/loop/...``, speed and torque -> ``/drive/...``, accelerometer
        blocks -> :meth:`log_accel`. Text fields (health, state) are not logged here.
        """
        groups: dict[type, list] = {}
        for s in samples:
            groups.setdefault(type(s), []).append(s)
        prefix = {
            sig.TwinState: "twin",
            sig.TruthState: "truth",
            sig.Estimate: "estimate",
            sig.Status: "status",
            sig.SpeedSample: "drive",
            sig.TorqueSample: "drive",
        }
        written: list[str] = []
        for kind, items in groups.items():
            if kind is sig.AccelBlock:
                written += self.log_accel(items, time_offset_ns)
                continue
            if kind not in prefix:
                raise TypeError(f"cannot log samples of type {kind.__name__}")
            src = prefix[kind]
            t = np.fromiter((s.t_ns for s in items), dtype=np.int64, count=len(items))
            if time_offset_ns:
                t += time_offset_ns
            cols: dict[str, np.ndarray] = {}
            for f in sig.field_names(kind):
                if f in NOT_PLOTTED:
                    continue
                values = [getattr(s, f) for s in items]
                if not all(v is None or (isinstance(v, int | float) and not isinstance(v, bool))
                           for v in values) or all(v is None for v in values):
                    continue  # text, flags and fields nobody sent
                if kind is sig.Status and f"status/{f}" not in DIRECT_PATHS:
                    continue
                cols[f"{src}/{f}"] = np.array(
                    [math.nan if v is None else v for v in values], dtype=np.float64)
            written += self.log_batch(t, cols)
        return written

    def log_accel(self, blocks: sig.AccelBlock | Iterable[sig.AccelBlock],
                  time_offset_ns: int = 0) -> list[str]:
        """Accelerometer blocks, one series per channel under ``/sensors/accel``, decimated
        by keeping every k-th sample of each block so that the rate is <= max_accel_rate_hz
        (times: data time plus ``time_offset_ns``)."""
        if isinstance(blocks, sig.AccelBlock):
            blocks = [blocks]
        times: dict[str, list[np.ndarray]] = {}
        values: dict[str, list[np.ndarray]] = {}
        for b in blocks:
            stride = max(1, math.ceil(b.rate_hz / self.max_accel_rate_hz - 1e-9))
            t = b.times_ns()[::stride] + time_offset_ns
            rows = np.asarray(b.samples, dtype=np.float64)[::stride]
            for j, ch in enumerate(b.channels):
                times.setdefault(ch, []).append(t)
                values.setdefault(ch, []).append(rows[:, j])
        written: list[str] = []
        for ch in times:
            path = f"{ACCEL_ROOT}/{ch}"
            self._style_auto(path)
            self.log_series(path, np.concatenate(times[ch]), np.concatenate(values[ch]))
            written.append(path)
        return written

    # -- spectrum and 2D view ----------------------------------------------------------------

    def log_spectrum(
        self,
        entity_path: str,
        freqs_hz: np.ndarray,
        amplitudes: np.ndarray,
        t_ns: int,
    ) -> None:
        """An amplitude spectrum at data time ``t_ns`` as a bar chart over frequency (Hz).
        A bare name (no ``/``) goes under ``/spectrum``."""
        f = np.asarray(freqs_hz, dtype=np.float64)
        a = np.asarray(amplitudes, dtype=np.float64)
        if f.shape != a.shape or f.ndim != 1:
            raise ValueError(f"freqs_hz and amplitudes must match, got {f.shape}, {a.shape}")
        if not entity_path.startswith("/"):
            entity_path = f"{SPECTRUM_ROOT}/{entity_path}"
        widths = np.diff(f, append=f[-1] + (f[-1] - f[-2] if f.size > 1 else 1.0))
        self._rec.set_time(TIMELINE, duration=np.timedelta64(int(t_ns), "ns"))
        try:
            self._rec.log(
                entity_path,
                rr.BarChart(a, abscissa=f, widths=widths.astype(np.float32), color=(31, 119, 180)),
            )
        finally:
            self._rec.reset_time()

    def log_spectra(
        self,
        t_ns: int,
        freqs_hz: np.ndarray,
        amplitudes: Mapping[str, np.ndarray],
    ) -> list[str]:
        """Running spectra at data time ``t_ns``, one bar chart per name under ``/spectrum``.

        The frequency axis and bar widths are logged once, statically, and again only when
        they change; each call logs only the amplitudes (float32), so that a spectrum a few
        times a second stays small in the file. Returns the entity paths written.
        """
        f = np.asarray(freqs_hz, dtype=np.float64)
        if f.ndim != 1 or f.size < 2:
            raise ValueError(f"freqs_hz must be 1-D with at least 2 values, got {f.shape}")
        axes = getattr(self, "_spectrum_axes", None)
        if axes is None:
            axes = self._spectrum_axes = {}
        written = []
        self._rec.set_time(TIMELINE, duration=np.timedelta64(int(t_ns), "ns"))
        try:
            for j, (name, amps) in enumerate(amplitudes.items()):
                a = np.asarray(amps, dtype=np.float32)
                if a.shape != f.shape:
                    raise ValueError(f"{name}: {a.shape} amplitudes for {f.shape} frequencies")
                path = name if name.startswith("/") else f"{SPECTRUM_ROOT}/{name}"
                if path not in axes or not np.array_equal(axes[path], f):
                    axes[path] = f.copy()
                    leaf = path.rsplit("/", 1)[-1]
                    color = (_ACCEL_COLORS[sig.ACCEL_CHANNELS.index(leaf)]
                             if leaf in sig.ACCEL_CHANNELS else _ACCEL_COLORS[j % 4])
                    widths = np.diff(f, append=2 * f[-1] - f[-2]).astype(np.float32)
                    # the axis without values (BarChart.from_fields fails without them)
                    full = rr.BarChart(np.zeros(f.size, np.float32), abscissa=f,
                                       widths=widths, color=color)
                    axis = [b for b in full.as_component_batches()
                            if "values" not in str(b.component_descriptor())]
                    self._rec.log(path, axis, static=True)
                self._rec.log(path, rr.BarChart(a))
                written.append(path)
        finally:
            self._rec.reset_time()
        return written

    def log_gear_view(
        self,
        t_ns: int,
        pinion_outline_xy: np.ndarray,
        gear_outline_xy: np.ndarray,
        pinion_center_xy: np.ndarray,
        gear_center_xy: np.ndarray,
        pinion_angle_rad: float,
        gear_angle_rad: float,
        line_of_action_xy: np.ndarray,
    ) -> None:
        """The 2D gear view at ``t_ns``: each outline (given in its gear's own frame, centre
        at the origin) rotated by its angle and moved to its centre; centres; line of action
        (an (N, 2) polyline in the fixed frame). Metres.

        The names of the gears stand outside their outlines, beyond the tip circle, away
        from the centre labels ``O_p`` and ``O_g`` (a strip's own label would sit at its
        middle, on top of the centre's)."""
        outlines = []
        for outline, centre, angle in (
            (pinion_outline_xy, pinion_center_xy, pinion_angle_rad),
            (gear_outline_xy, gear_center_xy, gear_angle_rad),
        ):
            xy = np.asarray(outline, dtype=np.float64)
            c, s = math.cos(angle), math.sin(angle)
            rot = np.array([[c, -s], [s, c]])
            placed = xy @ rot.T + np.asarray(centre, dtype=np.float64)
            if placed.shape[0] > 1 and not np.array_equal(placed[0], placed[-1]):
                placed = np.vstack([placed, placed[:1]])  # close the outline
            outlines.append(placed)
        names_xy = []
        for placed, centre in ((outlines[0], pinion_center_xy), (outlines[1], gear_center_xy)):
            c = np.asarray(centre, dtype=np.float64)
            tip = float(np.hypot(*(placed - c).T).max()) if placed.size else 0.0
            names_xy.append(c + np.array([0.0, -1.2 * tip]))
        rec = self._rec
        rec.set_time(TIMELINE, duration=np.timedelta64(int(t_ns), "ns"))
        try:
            rec.log(
                f"{GEARS_ROOT}/pinion",
                rr.LineStrips2D([outlines[0]], colors=[_COLORS["twin"]]),
            )
            rec.log(
                f"{GEARS_ROOT}/gear",
                rr.LineStrips2D([outlines[1]], colors=[_COLORS["estimate"]]),
            )
            rec.log(
                f"{GEARS_ROOT}/names",
                rr.Points2D(np.vstack(names_xy), labels=["pinion", "gear"], radii=[0.0],
                            colors=[_COLORS["twin"], _COLORS["estimate"]], show_labels=True),
            )
            rec.log(
                f"{GEARS_ROOT}/centers",
                rr.Points2D(
                    np.vstack([pinion_center_xy, gear_center_xy]).astype(np.float64),
                    labels=["O_p", "O_g"],
                    colors=[_COLORS["twin"], _COLORS["estimate"]],
                ),
            )
            rec.log(
                f"{GEARS_ROOT}/line_of_action",
                rr.LineStrips2D(
                    [np.asarray(line_of_action_xy, dtype=np.float64)], colors=[(120, 120, 120)]
                ),
            )
        finally:
            rec.reset_time()


def _ts(origin: str, name: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, name=name)


def _meshing_views(*, deflection: bool = False, mesh_force: bool = True) -> list:
    views = [
        _ts("/meshing/tvms", "Mesh stiffness (N/m)"),
        _ts("/meshing/dte", "DTE (m)"),
        _ts("/meshing/half_backlash", "Half backlash (m)"),
        _ts("/meshing/pressure_angle", "Pressure angle (rad)"),
        _ts("/meshing/contact_ratio", "Contact ratio"),
    ]
    if mesh_force:
        views.append(_ts("/meshing/mesh_force", "Mesh force (N)"))
    if deflection:
        views.append(_ts("/meshing/deflection_angle", "Deflection angle (rad)"))
    return views


def _spectrum_views(names: Iterable[str]) -> list:
    return [rrb.BarChartView(origin=f"{SPECTRUM_ROOT}/{n}", name=f"Spectrum of {n} (vs Hz)")
            for n in names]


def _gear_view() -> rrb.Spatial2DView:
    return rrb.Spatial2DView(origin=GEARS_ROOT, name="Gears (centre motion x50)")


def live_blueprint(*, estimator: bool = True,
                   channels: Iterable[str] = sig.ACCEL_CHANNELS) -> rrb.Blueprint:
    """What the live twin logs (``twin run``, ``demo``, ``replay``): the virtual sensor
    against truth, the meshing quantities, accelerometers and their running spectra, the
    drive, the gear view, the loop and (with the UKF) the filter's NIS."""
    estimates = rrb.Vertical(
        _ts("/meshing/center_distance", "Centre distance (m): twin, estimate, band, truth"),
        _ts("/bearing/clearance", "Bearing clearance (m): twin, estimate, band, truth"),
        name="Virtual sensor",
    )
    meshing = rrb.Grid(*_meshing_views(), name="Meshing")
    signals = rrb.Vertical(
        _ts(ACCEL_ROOT, "Accelerometers (m/s^2)"),
        rrb.Grid(*_spectrum_views(channels), name="Spectra"),
        rrb.Horizontal(_ts("/drive/speed", "Speed (rpm)"), _ts("/drive/torque", "Torques (N m)")),
        name="Signals",
    )
    bottom = [_ts("/centers", "Gear centres (m)"), _ts("/loop", "Loop")]
    if estimator:
        bottom.append(_ts("/filter", "Filter NIS"))
    gears = rrb.Vertical(_gear_view(), rrb.Horizontal(*bottom), row_shares=[2, 1],
                         name="Gears")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(estimates, meshing, name="Quantities"),
            rrb.Tabs(signals, gears, name="Signals and gears"),
        ),
        collapse_panels=False,
    )


def default_blueprint() -> rrb.Blueprint:
    """The live twin's blueprint with the UKF (see :func:`live_blueprint`)."""
    return live_blueprint()


def simulate_blueprint(spectra: Iterable[str] = ("x_p",)) -> rrb.Blueprint:
    """What ``twin simulate --rrd`` logs: the model's meshing quantities, gear centres,
    accelerations, the spectrum and the gear view (no estimate, clearance, loop or NIS)."""
    meshing = rrb.Grid(
        _ts("/meshing/center_distance", "Centre distance (m)"),
        *_meshing_views(deflection=True),
        name="Meshing",
    )
    signals = rrb.Vertical(_ts(ACCEL_ROOT, "Accelerations (m/s^2)"), *_spectrum_views(spectra),
                           name="Signals")
    gears = rrb.Vertical(_gear_view(), _ts("/centers", "Gear centres (m)"), row_shares=[2, 1],
                         name="Gears")
    return rrb.Blueprint(rrb.Horizontal(meshing, rrb.Tabs(signals, gears)),
                         collapse_panels=False)


def record_blueprint() -> rrb.Blueprint:
    """What ``twin record --rrd`` logs: the plant's true values, its drive and
    accelerometers, and the gear view."""
    truth = rrb.Grid(
        _ts("/meshing/center_distance", "True centre distance (m)"),
        _ts("/bearing/clearance", "True bearing clearance (m)"),
        *_meshing_views(mesh_force=False),
        name="Truth",
    )
    signals = rrb.Vertical(
        _ts(ACCEL_ROOT, "Accelerometers (m/s^2)"),
        rrb.Horizontal(_ts("/drive/speed", "Speed (rpm)"), _ts("/drive/torque", "Torques (N m)")),
        name="Signals",
    )
    return rrb.Blueprint(rrb.Horizontal(truth, rrb.Tabs(signals, rrb.Vertical(
        _gear_view(), name="Gears"))), collapse_panels=False)


def blueprint_views(blueprint: rrb.Blueprint) -> list[tuple[str, str, str]]:
    """``(view class, origin, name)`` of every view in a blueprint, depth first."""
    out: list[tuple[str, str, str]] = []

    def walk(item) -> None:
        if hasattr(item, "origin"):
            out.append((type(item).__name__, str(item.origin), str(item.name)))
            return
        for child in getattr(item, "contents", None) or []:
            walk(child)

    walk(blueprint.root_container)
    return out


def _rerun_cli() -> str | None:
    """The ``rerun`` executable shipped in the rerun-sdk wheel (or on PATH)."""
    beside = os.path.join(os.path.dirname(sys.executable), "rerun")
    try:
        import rerun_cli

        packaged = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    except ImportError:  # pragma: no cover - the CLI ships with the SDK
        packaged = ""
    for cand in (packaged, beside):
        if cand and os.access(cand, os.X_OK):
            return cand
    return shutil.which("rerun")


OPTIMIZE_MAX_BYTES = 256 * 1024**2
"""Larger files are left as they are by :func:`optimize_rrd` (the CLI holds a file in memory)."""


def optimize_rrd(path: str | os.PathLike[str], timeout_s: float = 120.0,
                 max_bytes: int | None = None) -> bool:
    """Compact a finished ``.rrd`` in place (``rerun rrd optimize``), blueprint included.

    A live run logs a few rows per series every fraction of a second, hence many small
    chunks; merging them gives the file ``rerun rrd stats`` expects (near its lower bound)
    and a faster viewer. Returns False, leaving the file as it was, when the CLI is
    missing or fails, or the file is over ``max_bytes`` (default :data:`OPTIMIZE_MAX_BYTES`).
    """
    path = os.fspath(path)
    max_bytes = OPTIMIZE_MAX_BYTES if max_bytes is None else max_bytes
    cli = _rerun_cli()
    if cli is None or not os.path.isfile(path) or os.path.getsize(path) > max_bytes:
        return False
    tmp = path + ".optimizing"
    try:
        done = subprocess.run([cli, "rrd", "optimize", path, "-o", tmp], capture_output=True,
                              timeout=timeout_s, env={**os.environ, "RUST_LOG": "warn"})
        if done.returncode != 0 or not os.path.isfile(tmp) or os.path.getsize(tmp) == 0:
            return False
        os.replace(tmp, path)
        return True
    except (OSError, subprocess.TimeoutExpired):
        return False
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


# --------------------------------------------------------------------------------------------
# Headless reading


SCALARS_COLUMN = "Scalars:scalars"


@dataclass
class RrdContents:
    """The temporal chunks of the first recording in an ``.rrd`` file.

    ``recovered`` is True when the file has no footer (the writer was killed or the file
    cut); its chunks were still read by a linear scan.
    """

    chunks: list[tuple[str, pa.RecordBatch]]
    """``(entity_path, record batch)`` of every non-static chunk, in file order."""
    static_entities: list[str]
    recovered: bool


class RrdError(ValueError):
    """The file is not a readable ``.rrd`` (not one, or damaged beyond the cut of a write)."""


_RRD_FILE_HEADER = 12  # b"RRF2", 4 bytes of version, 4 of options
_RRD_MESSAGE_HEADER = struct.Struct("<QQ")  # kind, payload length


def _complete_prefix(path: str, size: int) -> int:
    """Bytes of the file up to the end of its last complete message (a writer killed
    mid-message leaves a cut one)."""
    offset = _RRD_FILE_HEADER
    with open(path, "rb") as f:
        f.seek(offset)
        while offset + _RRD_MESSAGE_HEADER.size <= size:
            head = f.read(_RRD_MESSAGE_HEADER.size)
            _kind, length = _RRD_MESSAGE_HEADER.unpack(head)
            end = offset + _RRD_MESSAGE_HEADER.size + length
            if end > size:
                break
            f.seek(end)
            offset = end
    return offset


def _collect(path: str):
    from rerun.chunk import RrdReader

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        store = RrdReader(path).stream().collect()
    return store, any("footer" in str(w.message).lower() for w in caught)


def _one_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def read_rrd(path: str | os.PathLike[str]) -> RrdContents:
    """Read an ``.rrd`` file headlessly (``rerun.chunk.RrdReader``); works without footer,
    and on a file cut inside a message (a killed writer): then the complete messages before
    the cut are read (``recovered``). Raises :class:`RrdError` (one line) for a file that is
    not a readable ``.rrd``, ``FileNotFoundError`` for a missing one."""
    path = os.fspath(path)
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise RrdError(f"{path} is not a regular file (a directory, FIFO or device): not read")
    try:
        store, recovered = _collect(path)
    except Exception as exc:  # noqa: BLE001 - rerun raises RuntimeError with its reason
        cut = _complete_prefix(path, st.st_size) if st.st_size > _RRD_FILE_HEADER else 0
        if not (_RRD_FILE_HEADER < cut < st.st_size):
            raise RrdError(f"{path} is not a readable .rrd file: {_one_line(exc)}") from None
        with tempfile.TemporaryDirectory() as tmp:
            prefix = os.path.join(tmp, "prefix.rrd")
            with open(path, "rb") as src, open(prefix, "wb") as dst:
                dst.write(src.read(cut))
            try:
                store, _ = _collect(prefix)
            except Exception:  # noqa: BLE001 - damaged, not only cut
                raise RrdError(f"{path} is not a readable .rrd file: {_one_line(exc)}"
                               ) from None
            recovered = True
            warnings.warn(f"{path} is cut inside a message: read the first {cut} of "
                          f"{st.st_size} bytes", stacklevel=2)
    chunks: list[tuple[str, pa.RecordBatch]] = []
    static: list[str] = []
    for chunk in store.stream():
        if chunk.is_static:
            static.append(chunk.entity_path)
        elif chunk.num_rows:
            chunks.append((chunk.entity_path, chunk.to_record_batch()))
    return RrdContents(chunks=chunks, static_entities=static, recovered=recovered)


def chunk_times_ns(batch: pa.RecordBatch, timeline: str = TIMELINE) -> np.ndarray | None:
    """The chunk's times on ``timeline`` as int64 ns (None if the chunk is not on it)."""
    if timeline not in batch.schema.names:
        return None
    col = batch.column(timeline)
    return np.asarray(col.cast(pa.int64()).to_numpy(zero_copy_only=False), dtype=np.int64)


def chunk_scalars(batch: pa.RecordBatch) -> tuple[np.ndarray, np.ndarray] | None:
    """``(row index, value)`` of every scalar in a chunk (None if it holds no Scalars)."""
    if SCALARS_COLUMN not in batch.schema.names:
        return None
    col = batch.column(SCALARS_COLUMN)
    lengths = col.value_lengths().fill_null(0).to_numpy(zero_copy_only=False)
    rows = np.repeat(np.arange(len(col)), lengths)
    values = np.asarray(col.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
    return rows, values


def iter_series(contents: RrdContents) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(entity, times_ns, values)`` for every chunk of scalars on ``data_time``."""
    for entity, batch in contents.chunks:
        sc = chunk_scalars(batch)
        t = chunk_times_ns(batch)
        if sc is None or t is None:
            continue
        rows, values = sc
        yield entity, t[rows], values


def read_series(path: str | os.PathLike[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar series in an ``.rrd`` as ``{entity: (times_ns, values)}``, sorted by
    time (stable), values exactly as logged."""
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for entity, t, v in iter_series(read_rrd(path)):
        parts.setdefault(entity, []).append((t, v))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for entity, pieces in parts.items():
        t = np.concatenate([p[0] for p in pieces])
        v = np.concatenate([p[1] for p in pieces])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], v[order])
    return out
