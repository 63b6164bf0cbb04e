"""A Rerun view of a whole fleet: one entity per asset, on a wall-clock timeline.

``twin status --watch --rrd FILE`` (or ``--rerun-serve PORT``) logs, for every asset, the
clearance with its 2-sigma band, the centre distance, lag and real-time factor under
``/fleet/<asset>/...``; Rerun's time-series views then show the fleet side by side.
"""

from __future__ import annotations

import math
import os

from .rerun_sdk import rr

TIMELINE = "wall_time"
APPLICATION = "gear_twin_fleet"


class FleetRerunView:
    """Logs fleet snapshots (rows with the attributes of ``twin.cli.status.AssetRow``)."""

    def __init__(self, rrd_path: str | os.PathLike[str] | None = None,
                 serve_grpc_port: int | None = None) -> None:
        self.rec = rr.RecordingStream(APPLICATION)
        sinks = []
        if rrd_path is not None:
            sinks.append(rr.FileSink(os.fspath(rrd_path)))
        if serve_grpc_port is not None:
            sinks.append(rr.GrpcServerSink(bind_ip="127.0.0.1", port=int(serve_grpc_port)))
        if not sinks:
            raise ValueError("FleetRerunView needs an .rrd path or a port to serve on")
        self.rec.set_sinks(*sinks)

    def _scalar(self, path: str, value: float | None, scale: float = 1.0) -> None:
        if value is not None and math.isfinite(value):
            self.rec.log(path, rr.Scalars(value * scale))

    def log(self, rows: dict, t_unix_s: float) -> None:
        self.rec.set_time(TIMELINE, timestamp=t_unix_s)
        for name, r in rows.items():
            base = f"/fleet/{name}"
            c, s = r.bearing_clearance_m, r.bearing_clearance_std_m
            self._scalar(f"{base}/clearance_um/estimate", c, 1e6)
            if c is not None and s is not None and math.isfinite(c) and math.isfinite(s):
                self._scalar(f"{base}/clearance_um/plus_2_sigma", c + 2 * s, 1e6)
                self._scalar(f"{base}/clearance_um/minus_2_sigma", c - 2 * s, 1e6)
            self._scalar(f"{base}/center_distance_mm", r.center_distance_m, 1e3)
            self._scalar(f"{base}/lag_s", r.lag_s)
            self._scalar(f"{base}/realtime_factor", r.realtime_factor)
            self.rec.log(f"{base}/state", rr.TextLog(f"{r.state} / {r.health}"))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
