"""The JSON summary of a run (``twin run --json``, ``twin replay --json``, ``twin demo``)."""

from __future__ import annotations

from twin.loop_report import LoopSummary


def summary_dict(s: LoopSummary, *, live: bool = False) -> dict:
    """The JSON-ready summary of a run (keys as documented for ``twin replay --json``);
    ``live`` adds the latency percentiles (a replay's depend only on the machine)."""
    est_src = s.last_estimate if s.last_estimate is not None else s.last_state
    estimate = None
    if est_src is not None:
        estimate = {
            "t_ns": est_src.t_ns,
            "center_distance_m": est_src.center_distance_m,
            "center_distance_std_m": getattr(est_src, "center_distance_std_m", None),
            "bearing_clearance_m": est_src.bearing_clearance_m,
            "bearing_clearance_std_m": getattr(est_src, "bearing_clearance_std_m", None),
            "source": "estimator" if s.last_estimate is not None else "open_loop",
        }
        if s.last_estimate is not None:
            estimate["health"] = s.last_estimate.health
    c = s.counters
    out: dict = {
        "duration_s": s.duration_s,
        "wall_s": s.wall_s,
        "processing_s": c.processing_s,
        "realtime_factor": s.realtime_factor,
        "messages": {"accepted": c.accepted, "rejected": c.rejected,
                     "rejected_by_reason": dict(c.rejected_by_reason)},
        "shed": {"blocks": c.shed, "by_reason": dict(c.shed_by_reason)},
        "lost": {"messages": c.lost, "by_stream": dict(c.lost_by_stream)},
        "blocks": c.blocks,
        "samples": c.samples,
        "held_blocks": c.held_blocks,
        "gap_samples": c.gap_samples,
        "restarts": c.restarts,
        "tracker_resets": c.tracker_resets,
        "tracker_resumes": c.tracker_resumes,
        "sink_errors": c.sink_errors,
        "estimate": estimate,
    }
    if live:
        out["latency_ms_p50"] = s.latency_ms_p50
        out["latency_ms_p99"] = s.latency_ms_p99
    if s.truth is not None and estimate is not None:
        tr = s.truth
        out["truth"] = {
            "t_ns": tr.t_ns,
            "center_distance_m": tr.center_distance_m,
            "center_distance_std_m": 0.0,
            "bearing_clearance_m": tr.bearing_clearance_m,
            "bearing_clearance_std_m": 0.0,
        }
        out["error"] = {
            "center_distance_m": estimate["center_distance_m"] - tr.center_distance_m,
            "center_distance_std_m": estimate["center_distance_std_m"],
            "bearing_clearance_m": estimate["bearing_clearance_m"] - tr.bearing_clearance_m,
            "bearing_clearance_std_m": estimate["bearing_clearance_std_m"],
        }
    return out
