"""Rerun logging: files verify, values and times read back exactly, live gRPC recording."""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bridges import rerun_log as br
from twin import signals as sig

RERUN = Path(sys.executable).with_name("rerun")
needs_cli = pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not installed")


def _verify(path: Path) -> None:
    out = subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _states(n: int, t0: int = 3) -> tuple[list, list, list]:
    rng = np.random.default_rng(1)
    t = t0 + np.arange(n, dtype=np.int64) * 1_000_003  # not a round number of ns
    twin = [sig.TwinState(int(ti), *[float(v) for v in rng.normal(size=13)]) for ti in t]
    truth = [sig.TruthState(int(ti), *[float(v) for v in rng.normal(size=7)]) for ti in t]
    est = [
        sig.Estimate(
            int(ti),
            *[float(v) for v in rng.normal(size=12)],
            nis=float(rng.random()),
            health="ok",
        )
        for ti in t
    ]
    return twin, truth, est


def test_no_sink_is_refused():
    with pytest.raises(ValueError, match="sink"):
        br.RerunLogger()


def test_entity_tree_names():
    assert br.entity_for("twin/center_distance_m") == "/meshing/center_distance/twin"
    assert br.entity_for("truth.bearing_clearance_m") == "/bearing/clearance/truth"
    assert br.entity_for("estimate/half_backlash_m") == "/meshing/half_backlash/estimate"
    assert br.entity_for("twin/mesh_stiffness_N_per_m") == "/meshing/tvms/twin"
    assert br.entity_for("sensors/a_xp") == "/sensors/accel/a_xp"
    assert br.entity_for("a_yg") == "/sensors/accel/a_yg"
    assert br.entity_for("status/lag_s") == "/loop/lag_s"
    assert br.entity_for("/custom/path") == "/custom/path"
    assert br.entity_for("estimate/hertz_constant_N_per_m1p5") == "/bearing/hertz_constant/estimate"
    with pytest.raises(KeyError, match="no entity path"):
        br.entity_for("nowhere/center_distance_m")


def test_every_field_of_every_output_has_an_entity_path():
    """A field added to twin.signals must not make the Rerun sink lose whole batches."""
    import dataclasses

    from twin import signals as sig

    sources = {sig.TwinState: "twin", sig.TruthState: "truth", sig.Estimate: "estimate",
               sig.Status: "status"}
    for kind, source in sources.items():
        quantities = [f.name for f in dataclasses.fields(kind) if "_std" not in f.name]
        paths = [br.entity_for(f"{source}/{name}") for name in quantities]
        assert all(p.startswith("/") for p in paths)
        assert len(set(paths)) == len(paths), kind  # two quantities never share a path
    drive = [f"drive/{f.name}" for kind in (sig.SpeedSample, sig.TorqueSample)
             for f in dataclasses.fields(kind) if f.name not in ("t_ns", "seq")]
    paths = [br.entity_for(name) for name in drive]
    assert len(set(paths)) == len(paths) and all(p.startswith("/drive/") for p in paths)


@needs_cli
def test_live_plant_samples_with_sequence_numbers_are_logged(tmp_path):
    """A live plant numbers every message (``seq``) and may leave out the optional angle:
    the drive, the truth and the blocks are all logged, the numbers are not plotted, and a
    missing value is a gap (NaN), not a lost batch. (``drive/seq`` once had no entity path
    and made the Rerun sink of every live twin drop everything it was given.)"""
    path = tmp_path / "live.rrd"
    n = 50
    t = np.arange(n, dtype=np.int64) * 1_000_000
    speed = [sig.SpeedSample(int(ti), 3500.0 + i, angle_rad=None if i % 7 == 3 else 0.1 * i,
                             seq=i) for i, ti in enumerate(t)]
    torque = [sig.TorqueSample(int(ti), 300.0, 290.0 + i, seq=None if i == 0 else i)
              for i, ti in enumerate(t)]
    _, truth, _ = _states(n, t0=0)
    truth = [dataclasses.replace(s, t_ns=int(ti), seq=i)
             for i, (s, ti) in enumerate(zip(truth, t, strict=True))]
    block = sig.AccelBlock(t0_ns=0, rate_hz=10_000.0, channels=sig.ACCEL_CHANNELS,
                           samples=np.ones((100, 4)), seq=0)
    with br.RerunLogger(rrd_path=path) as lg:
        written = lg.log_samples(speed + torque + truth + [block])
    assert not [w for w in written if w.endswith("/seq")]
    _verify(path)
    series = br.read_series(path)
    np.testing.assert_array_equal(series["/drive/speed"][1], [s.speed_rpm for s in speed])
    angle = series["/drive/shaft_angle"][1]
    assert np.isnan(angle[3]) and angle[4] == 0.4
    np.testing.assert_array_equal(series["/drive/torque/load"][1], [s.load_torque_Nm
                                                                    for s in torque])
    np.testing.assert_array_equal(series[br.entity_for("truth/center_distance_m")][1],
                                  [s.center_distance_m for s in truth])
    assert "/sensors/accel/a_xp" in series


@needs_cli
def test_batches_read_back_exactly_and_verify(tmp_path):
    path = tmp_path / "twin.rrd"
    twin, truth, est = _states(500)
    with br.RerunLogger(rrd_path=path, recording_id="test-rec") as lg:
        written = lg.log_samples(twin + truth + est)
    assert "/meshing/center_distance/band_lo" in written
    _verify(path)
    series = br.read_series(path)
    t = np.array([s.t_ns for s in twin], dtype=np.int64)
    for src, samples in (("twin", twin), ("truth", truth), ("estimate", est)):
        for f in ("center_distance_m", "bearing_clearance_m", "half_backlash_m"):
            ent = br.entity_for(f"{src}/{f}")
            times, values = series[ent]
            assert times.dtype == np.int64
            np.testing.assert_array_equal(times, t)
            np.testing.assert_array_equal(values, [getattr(s, f) for s in samples])
    mean = np.array([e.center_distance_m for e in est])
    std = np.array([e.center_distance_std_m for e in est])
    np.testing.assert_array_equal(series["/meshing/center_distance/band_hi"][1], mean + 2.0 * std)
    np.testing.assert_array_equal(series["/meshing/center_distance/band_lo"][1], mean - 2.0 * std)
    np.testing.assert_array_equal(series["/filter/nis"][1], [e.nis for e in est])
    # the blueprint travels with the recording
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    assert reader.blueprints(), "no blueprint in the file"
    assert reader.recordings()[0].recording_id == "test-rec"


def test_log_series_exact_ns_and_rejects_float_times(tmp_path):
    path = tmp_path / "s.rrd"
    t = np.array([0, 1, 999_999_999, 2**53 + 1, 2**62 + 12345], dtype=np.int64)
    v = np.array([0.1, -1e-300, 1e300, np.pi, 7.0])
    with br.RerunLogger(rrd_path=path) as lg:
        lg.log_series("/x", t, v, name="x (m)", color=(1, 2, 3))
        with pytest.raises(TypeError, match="integer"):
            lg.log_series("/y", t.astype(float), v)
    times, values = br.read_series(path)["/x"]
    np.testing.assert_array_equal(times, t)
    np.testing.assert_array_equal(values, v)


def test_accel_decimated_to_2khz(tmp_path):
    path = tmp_path / "a.rrd"
    rng = np.random.default_rng(3)
    blocks = [
        sig.AccelBlock(10_000_000 * k, 20_000.0, sig.ACCEL_CHANNELS, rng.normal(size=(200, 4)))
        for k in range(20)
    ]
    with br.RerunLogger(rrd_path=path) as lg:
        lg.log_samples(blocks)
    series = br.read_series(path)
    all_t = np.concatenate([b.times_ns() for b in blocks])
    all_v = np.concatenate([b.samples for b in blocks])
    for j, ch in enumerate(sig.ACCEL_CHANNELS):
        times, values = series[f"/sensors/accel/{ch}"]
        assert len(times) == 20 * 20  # 20 kHz -> 2 kHz
        np.testing.assert_array_equal(times, all_t[::10])
        np.testing.assert_array_equal(values, all_v[::10, j])
        rate = 1e9 / np.diff(times).mean()
        assert rate <= 2000.0 + 1e-6


@needs_cli
def test_gear_view_and_spectrum(tmp_path):
    path = tmp_path / "g.rrd"
    th = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    star = np.c_[np.cos(th), np.sin(th)] * (1 + 0.1 * (np.arange(60) % 2))[:, None] * 0.02
    freqs = np.linspace(0, 5000, 257)
    amps = np.abs(np.sin(freqs / 300.0))
    with br.RerunLogger(rrd_path=path) as lg:
        for k in range(5):
            lg.log_gear_view(
                t_ns=20_000_000 * k,
                pinion_outline_xy=star,
                gear_outline_xy=star * 1.5,
                pinion_center_xy=np.array([0.0, 0.0]),
                gear_center_xy=np.array([0.05, 1e-5 * k]),
                pinion_angle_rad=0.1 * k,
                gear_angle_rad=-0.08 * k,
                line_of_action_xy=np.array([[0.01, -0.01], [0.03, 0.01]]),
            )
            lg.log_spectrum("x_p", freqs, amps * k, 20_000_000 * k)
    _verify(path)
    contents = br.read_rrd(path)
    pinion = [b for e, b in contents.chunks if e == "/gears/pinion"]
    times = np.concatenate([br.chunk_times_ns(b) for b in pinion])
    np.testing.assert_array_equal(np.sort(times), 20_000_000 * np.arange(5))
    # the last pinion outline is the input rotated by 0.4 rad, closed
    last = max(pinion, key=lambda b: br.chunk_times_ns(b).max())
    row = int(np.argmax(br.chunk_times_ns(last)))
    strip = np.array(last.column("LineStrips2D:strips")[row].as_py()[0])
    c, s = math.cos(0.4), math.sin(0.4)
    expected = star @ np.array([[c, -s], [s, c]]).T
    np.testing.assert_allclose(strip[:-1], expected, atol=1e-8)
    np.testing.assert_allclose(strip[-1], strip[0])
    spectra = [b for e, b in contents.chunks if e == "/spectrum/x_p"]
    assert sum(b.num_rows for b in spectra) == 5
    # the gears' names stand outside their tip circles, not on the centre labels
    names = [b for e, b in contents.chunks if e == "/gears/names"]
    pos = np.array(names[-1].column("Points2D:positions")[0].as_py())
    assert names[-1].column("Points2D:labels")[0].as_py() == ["pinion", "gear"]
    tip = 0.022
    assert np.hypot(*pos[0]) >= 1.2 * tip - 1e-9
    assert np.hypot(*(pos[1] - [0.05, 4e-5])) >= 1.2 * 1.5 * tip - 1e-9
    assert not any("LineStrips2D:labels" in b.schema.names and
                   b.column("LineStrips2D:labels").null_count < b.num_rows
                   for e, b in contents.chunks if e in ("/gears/pinion", "/gears/gear"))


def test_running_spectra_log_their_axis_once(tmp_path):
    path = tmp_path / "sp.rrd"
    freqs = np.linspace(0.0, 5000.0, 1025)
    with br.RerunLogger(rrd_path=path) as lg:
        for k in range(6):
            amps = {ch: np.full(1025, 0.5 * k + j) for j, ch in enumerate(sig.ACCEL_CHANNELS)}
            written = lg.log_spectra(500_000_000 * k, freqs, amps)
        with pytest.raises(ValueError):
            lg.log_spectra(0, freqs, {"a_xp": np.zeros(3)})
    assert written == [f"/spectrum/{ch}" for ch in sig.ACCEL_CHANNELS]
    contents = br.read_rrd(path)
    assert {f"/spectrum/{ch}" for ch in sig.ACCEL_CHANNELS} <= set(contents.static_entities)
    for j, ch in enumerate(sig.ACCEL_CHANNELS):
        chunks = [b for e, b in contents.chunks if e == f"/spectrum/{ch}"]
        assert sum(b.num_rows for b in chunks) == 6
        assert all("BarChart:abscissa" not in b.schema.names for b in chunks)  # static only
        last = max(chunks, key=lambda b: br.chunk_times_ns(b).max())
        row = int(np.argmax(br.chunk_times_ns(last)))
        values = np.array(last.column("BarChart:values")[row].as_py()[0]["buffer"])
        np.testing.assert_array_equal(values, np.full(1025, 2.5 + j, np.float32))
    static = {e: b for e, b in _static_chunks(path)}
    axis = static["/spectrum/a_xp"]
    np.testing.assert_array_equal(axis.column("BarChart:abscissa")[0].as_py()[0]["buffer"],
                                  freqs)


def _static_chunks(path):
    from rerun.chunk import RrdReader

    for chunk in RrdReader(path).stream().collect().stream():
        if chunk.is_static:
            yield chunk.entity_path, chunk.to_record_batch()


def test_blueprints_list_their_views():
    live = {o for _k, o, _n in br.blueprint_views(br.live_blueprint())}
    assert {"/gears", "/spectrum/a_xp", "/filter", "/loop", "/bearing/clearance"} <= live
    assert "/filter" not in {o for _k, o, _n in br.blueprint_views(
        br.live_blueprint(estimator=False))}
    sim = {o for _k, o, _n in br.blueprint_views(br.simulate_blueprint())}
    assert "/spectrum/x_p" in sim and not sim & {"/bearing/clearance", "/loop", "/filter"}
    rec = {o for _k, o, _n in br.blueprint_views(br.record_blueprint())}
    assert "/gears" in rec and not rec & {"/loop", "/filter", "/centers"}
    # the logger's default is the live UKF one (the live commands replace it only without UKF)
    assert br.blueprint_views(br.default_blueprint()) == br.blueprint_views(br.live_blueprint())
    kinds = {k for k, _o, _n in br.blueprint_views(br.live_blueprint())}
    assert kinds == {"TimeSeriesView", "BarChartView", "Spatial2DView"}


def _chunk_count(path) -> int:
    """Chunks as stored in the file (read_rrd's store would compact them on reading)."""
    from rerun.chunk import RrdReader

    return len(list(RrdReader(path).stream().to_chunks()))


@needs_cli
def test_optimize_merges_small_chunks_and_keeps_values_and_blueprint(tmp_path):
    path = tmp_path / "many.rrd"
    rng = np.random.default_rng(4)
    with br.RerunLogger(rrd_path=path, recording_id="opt") as lg:
        for k in range(60):  # what a live sink does: a few rows per series, many times
            t = np.arange(k * 50, (k + 1) * 50, dtype=np.int64) * 100_000
            lg.log_batch(t, {"twin/center_distance_m": rng.normal(size=50),
                             "twin/dte_m": rng.normal(size=50)})
    before = br.read_series(path)
    n_before = _chunk_count(path)
    assert br.optimize_rrd(path)
    assert _chunk_count(path) <= n_before / 20
    after = br.read_series(path)
    assert before.keys() == after.keys()
    for e in before:
        np.testing.assert_array_equal(before[e][0], after[e][0])
        np.testing.assert_array_equal(before[e][1], after[e][1])
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    assert reader.blueprints() and reader.recordings()[0].recording_id == "opt"
    _verify(path)
    assert not br.optimize_rrd(tmp_path / "missing.rrd")
    size = path.stat().st_size
    assert not br.optimize_rrd(path, max_bytes=size - 1) and path.stat().st_size == size


@needs_cli
def test_live_grpc_recorded_headlessly(tmp_path):
    """A `rerun <url> --save` subprocess records the loopback gRPC stream without a display."""
    port, rec_port = _free_port(), _free_port()
    out = tmp_path / "live.rrd"
    also = tmp_path / "also.rrd"
    lg = br.RerunLogger(serve_grpc_port=port, rrd_path=also)
    assert lg.grpc_url is not None and "127.0.0.1" in lg.grpc_url
    proc = subprocess.Popen(
        [
            str(RERUN),
            lg.grpc_url,
            "--save",
            str(out),
            "--bind",
            "127.0.0.1",
            "--port",
            str(rec_port),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the CLI wrapper has a child: signal the whole group
    )
    try:
        t = np.arange(1000, dtype=np.int64) * 500_001
        v = np.sin(np.arange(1000) * 0.01)
        lg.log_series("/meshing/tvms/twin", t, v)
        lg.flush()
        deadline = time.monotonic() + 8.0
        while time.monotonic() < deadline:
            if out.exists() and out.stat().st_size > 20_000:
                try:
                    if len(br.read_series(out).get("/meshing/tvms/twin", ([],))[0]) == 1000:
                        break
                except Exception:
                    pass
            time.sleep(0.2)
        lg.close()
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=10)
    finally:
        lg.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    times, values = br.read_series(out)["/meshing/tvms/twin"]
    np.testing.assert_array_equal(times, t)
    np.testing.assert_array_equal(values, v)
    times2, values2 = br.read_series(also)["/meshing/tvms/twin"]
    np.testing.assert_array_equal(times2, t)


def test_killed_writer_rrd_is_still_readable(tmp_path):
    path = tmp_path / "killed.rrd"
    code = (
        "import sys, time, numpy as np\n"
        "from bridges.rerun_log import RerunLogger\n"
        "lg = RerunLogger(rrd_path=sys.argv[1])\n"
        "t = np.arange(3000, dtype=np.int64) * 1000\n"
        "lg.log_series('/a', t, t * 0.5)\n"
        "lg.flush()\n"
        "print('ok', flush=True)\n"
        "time.sleep(60)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ok"
        proc.kill()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    contents = br.read_rrd(path)
    assert contents.recovered
    times, values = br.read_series(path)["/a"]
    np.testing.assert_array_equal(times, np.arange(3000) * 1000)


def test_positive_quantities_get_the_lognormal_band():
    """The clearance's prior, 16.49 +- 21.61 um (ln c ~ N(ln 10 um, 1)): its 2-sigma band is
    10 um e^-2 .. 10 um e^2, not one that reaches -26.7 um; a tight estimate's band is
    mean -/+ 2 std to first order; the centre distance keeps the Gaussian band."""
    mean = np.array([10e-6 * math.exp(0.5), 17e-6])
    std = np.array([10e-6 * math.exp(0.5) * math.sqrt(math.e - 1.0), 0.15e-6])
    lo, hi = br.band(mean, std, 2.0, "bearing_clearance_m" in br.LOGNORMAL_FIELDS)
    np.testing.assert_allclose([lo[0], hi[0]], [10e-6 * math.exp(-2.0), 10e-6 * math.exp(2.0)],
                               rtol=1e-12)
    np.testing.assert_allclose([lo[1], hi[1]], [17e-6 - 0.3e-6, 17e-6 + 0.3e-6], rtol=1e-3)
    assert "center_distance_m" not in br.LOGNORMAL_FIELDS
    lo, hi = br.band(np.array([0.2]), np.array([1e-3]), 2.0, False)
    assert (lo[0], hi[0]) == (0.2 - 2e-3, 0.2 + 2e-3)
