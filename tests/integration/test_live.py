"""The live twin over Zenoh on loopback: in one process, across processes, through a router,
fed by a client written from docs/protocol.md, and surviving killed plants and twins."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from bridges import codec
from bridges import mcap_io as bm
from bridges import zenoh_io as bz
from bridges.sinks import McapSink, ZenohSink
from bridges.sources import McapSource, ZenohSource
from twin.cli import main as cli_main
from twin.loop import IterSource, LoopConfig, OutputBatch, TwinLoop
from twin.model import build_model
from twin.params import song2025
from twin.signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, TorqueSample, TwinState
from twin.simulation import static_equilibrium
from twin.tracking import OpenLoopTracker

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parents[2]
RECORDING = ROOT / "recordings" / "constant_1000rpm_10um.mcap"


@pytest.fixture(scope="module")
def tracker_factory():
    model = build_model(song2025())
    lo = model.params.loads
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return lambda: OpenLoopTracker(model, y0)


class ListSink:
    """Keeps every batch (the test's window on what the loop produced)."""

    def __init__(self) -> None:
        self.states: list[TwinState] = []
        self.statuses: list = []
        self.inputs: list = []
        self.estimates: list = []

    def write(self, batch: OutputBatch) -> None:
        self.states += batch.states
        self.statuses += batch.statuses
        self.inputs += batch.inputs
        self.estimates += batch.estimates

    def close(self) -> None:
        pass


def _drive(n_blocks: int, t_start: int = 0, rpm: float = 1000.0) -> list:
    """Speed and torque at 1 kHz up to each block's end, then the 10 ms block (plant order)."""
    rng = np.random.default_rng(n_blocks)
    out: list = []
    t = t_start
    for k in range(n_blocks):
        t0 = t_start + k * 10_000_000
        while t <= t0 + 10_000_000:
            out.append(SpeedSample(t, rpm + 1e-6 * (t - t_start) * 1e-3))
            out.append(TorqueSample(t, 300.0 + 0.5 * np.sin(t * 1e-7), 300.0))
            t += 1_000_000
        out.append(AccelBlock(t0, 10_000.0, ACCEL_CHANNELS, rng.normal(size=(100, 4))))
    return out


def _drain_until(sub: bz.PollingSubscriber, pred, timeout_s: float = 20.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got += sub.drain()
        if pred(got):
            break
        time.sleep(0.005)
    return got


@contextmanager
def _twin(session, prefix: str, tracker, sinks=(), cfg: LoopConfig | None = None
          ) -> Iterator[tuple[TwinLoop, dict]]:
    """The twin's loop on a Zenoh session, in a thread, until the block ends."""
    source = ZenohSource(session, prefix)
    zsink = ZenohSink(session, prefix)
    loop = TwinLoop(tracker, [*sinks, zsink], cfg or LoopConfig())
    stop = threading.Event()
    box: dict = {}

    def work() -> None:
        try:
            box["summary"] = loop.run(source, should_stop=stop.is_set, stop_when_exhausted=False)
        except BaseException as exc:  # surfaced by the test below
            box["error"] = exc

    th = threading.Thread(target=work, daemon=True)
    th.start()
    try:
        yield loop, box
    finally:
        stop.set()
        th.join(20)
        source.close()
        zsink.close()
        assert "error" not in box, box.get("error")


def _wait(pred, timeout_s: float = 20.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


@contextmanager
def _proc(*args: str) -> Iterator[subprocess.Popen]:
    proc = subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=20)


def _replay_states(items, tracker) -> list[TwinState]:
    sink = ListSink()
    TwinLoop(tracker, [sink]).run(IterSource(items))
    return sink.states


def test_plant_and_twin_in_one_process_match_a_replay(tracker_factory):
    prefix = "test/inproc"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    items = _drive(60)
    sink = ListSink()
    with bz.open_session(bz.make_config(listen=[endpoint])) as ts, \
            bz.open_session(bz.make_config(connect=[endpoint])) as ps:
        listener = bz.PollingSubscriber(ps, f"{prefix}/twin/*")
        with _twin(ts, prefix, tracker_factory(), [sink]) as (loop, _box):
            pubs = {t: bz.Publisher(ps, f"{prefix}/{t}") for t in ("drive/speed", "drive/torque",
                                                                   "sensors/accel")}
            token = bz.declare_liveliness_token(ps, bz.alive_key(prefix, "plant"))
            assert pubs["sensors/accel"].wait_for_subscribers(10)
            for x in items:  # as fast as it goes: back-pressure, never loss
                pubs[x.TOPIC].put(codec.encode(x))
            _wait(lambda: loop.blocks == 60, what="60 blocks")
            token.undeclare()
            _wait(lambda: loop.state == "stale_input", 5, "stale_input after the leave")
            # the status saying so goes out through the Zenoh sink's thread: wait for it
            got = _drain_until(listener, lambda g: any(
                k.endswith("twin/status") and json.loads(p)["accepted"] == len(items)
                and json.loads(p)["state"] == "stale_input" for k, p in g))
            # while stale, the twin still serves its last state to a late reader
            replies = {str(r.ok.key_expr): json.loads(r.ok.payload.to_bytes())
                       for r in ps.get(f"{prefix}/twin/last/*", timeout=5.0) if r.ok}
        for p in pubs.values():
            p.close()
        listener.close()
    assert loop.accepted == len(items) and loop.rejected == 0 and loop.held_blocks == 0
    # the same messages replayed give the same states, bit for bit
    assert sink.states == _replay_states(items, tracker_factory())
    # and the state published on Zenoh (decimated to 100 Hz) is the twin's own
    published = [codec.decode(TwinState, p) for k, p in got if k.endswith("twin/state")]
    assert published and set(published) <= set(sink.states)
    assert np.all(np.diff([s.t_ns for s in published]) >= 10_000_000)
    assert set(replies) == {f"{prefix}/twin/last/{n}" for n in ("state", "status")}
    assert replies[f"{prefix}/twin/last/state"]["t_ns"] == sink.states[-1].t_ns
    assert replies[f"{prefix}/twin/last/status"]["state"] == "stale_input"


def test_plant_process_and_twin_match_the_replay_of_the_recording(tracker_factory, tmp_path):
    prefix = "test/procs"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    out = tmp_path / "live.mcap"
    with bz.open_session(bz.make_config(listen=[endpoint])) as ts:
        mcap_sink = McapSink(out)
        with _twin(ts, prefix, tracker_factory(), [mcap_sink]) as (loop, _box), \
                _proc("-m", "twin.cli", "plant", "--drive", str(RECORDING), "--speedup", "8",
                      "--prefix", prefix, "--connect", endpoint) as plant:
            assert plant.wait(60) == 0, plant.stderr.read()
            _wait(lambda: loop.state == "stale_input", 10, "the plant's leave")
        mcap_sink.close()
    source = McapSource(RECORDING)
    replay = ListSink()
    TwinLoop(tracker_factory(), [replay]).run(source)
    live = list(bm.read_samples(out, topics=["/twin/state"]))
    # Tolerance: none. The loop integrates a block only once its inputs are covered, so the
    # live run sees exactly the replay's segments.
    assert live == replay.states and len(live) == 4000
    assert loop.accepted == source.messages and loop.rejected == 0
    # the twin's own file replays as the drive: its inputs are the recording's
    again = ListSink()
    TwinLoop(tracker_factory(), [again]).run(McapSource(out))
    assert again.states == replay.states


def test_through_a_router_with_plant_and_twin_as_clients(tracker_factory):
    prefix = "test/router"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    with _proc("-m", "bridges.zenoh_io", "--router", endpoint) as router:
        client = bz.make_config(connect=[endpoint], mode="client")
        with bz.open_session(client) as ts:
            with _twin(ts, prefix, tracker_factory()) as (loop, _box), \
                    _proc("-m", "twin.cli", "plant", "--drive", str(RECORDING), "--speedup",
                          "8", "--prefix", prefix, "--mode", "client", "--connect",
                          endpoint) as plant:
                assert plant.wait(60) == 0, plant.stderr.read()
                _wait(lambda: loop.state == "stale_input", 10, "leave")
            assert loop.blocks == 400 and loop.rejected == 0 and loop.held_blocks == 0
        router.send_signal(signal.SIGTERM)
        assert router.wait(10) == 0


# A client written only from docs/protocol.md: plain zenoh + json, nothing of this project.
THIRD_PARTY = r"""
import json, math, sys, time
import zenoh

endpoint, prefix = sys.argv[1], sys.argv[2]
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("scouting/gossip/enabled", "false")
conf.insert_json5("listen/endpoints", "[]")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
statuses, states = [], []
with zenoh.open(conf) as s:
    sub = s.declare_subscriber(prefix + "/twin/**", zenoh.handlers.FifoChannel(10000))
    token = s.liveliness().declare_token(prefix + "/alive/plant")
    block = zenoh.CongestionControl.BLOCK
    pubs = {t: s.declare_publisher(prefix + "/" + t, congestion_control=block)
            for t in ("drive/speed", "drive/torque", "sensors/accel")}
    time.sleep(0.5)  # let the twin's subscribers match
    def send(topic, obj):
        pubs[topic].put(json.dumps(obj, separators=(",", ":")))
    ch = ["a_xp", "a_yp", "a_xg", "a_yg"]
    for k in range(50):
        t0 = k * 10_000_000
        for i in range(11):
            t = t0 + i * 1_000_000
            if i == 0 and k:
                continue
            send("drive/speed", {"t_ns": t, "speed_rpm": 1500.0})
            send("drive/torque", {"t_ns": t, "input_torque_Nm": 300.0, "load_torque_Nm": 300.0})
        rows = [[0.1 * math.sin(2 * math.pi * 500 * (t0 + 1e5 * i) * 1e-9 + c) for c in range(4)]
                for i in range(100)]
        send("sensors/accel", {"t0_ns": t0, "rate_hz": 10000.0, "channels": ch, "samples": rows})
        if k == 20:  # the faults
            pubs["drive/speed"].put(b"not json{")
            send("drive/speed", {"t_ns": t0 + 20_000_000})
            send("drive/speed", {"t_ns": "soon", "speed_rpm": 1500.0})
            pubs["drive/torque"].put(b'{"t_ns": 1, "input_torque_Nm": NaN, "load_torque_Nm": 0}')
            send("sensors/accel", {"t0_ns": t0 + 10_000_000, "rate_hz": -10000.0,
                                   "channels": ch, "samples": rows})
            send("drive/speed", {"t_ns": t0, "speed_rpm": 1500.0})
            send("drive/speed", {"t_ns": t0 + 10_000_000, "speed_rpm": 1500.0})
            send("sensors/accel", {"t0_ns": t0, "rate_hz": 10000.0, "channels": ch,
                                   "samples": rows})
            big = {"t0_ns": t0 + 10_000_000, "rate_hz": 10000.0, "channels": ch,
                   "samples": [[123456.789012345] * 4] * 10000}
            payload = json.dumps(big)
            pubs["sensors/accel"].put(payload + " " * (4 * 1024 * 1024 + 1 - len(payload)))
        time.sleep(0.002)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        r = sub.try_recv()
        if r is None:
            time.sleep(0.005)
            continue
        msg = json.loads(r.payload.to_bytes())
        key = str(r.key_expr)
        if key.endswith("/twin/status"):
            statuses.append(msg)
            if msg["accepted"] >= 2 * (1 + 50 * 10) + 50:  # every good message
                break
        elif key.endswith("/twin/state"):
            states.append(msg["t_ns"])
    token.undeclare()
    print(json.dumps({"status": statuses[-1] if statuses else None, "states": len(states)}))
"""


def test_a_client_written_from_the_protocol_document_with_faults(tmp_path):
    prefix = "test/thirdparty"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    out = tmp_path / "twin.mcap"
    with _proc("-m", "twin.cli", "run", "--listen", endpoint, "--prefix", prefix,
               "--estimator", "none", "--exit-when-plant-leaves", "--json", "--mcap",
               str(out)) as twin:
        line = twin.stdout.readline()
        assert line.startswith("twin run: ready"), line + twin.stderr.read()
        client = subprocess.run([sys.executable, "-c", THIRD_PARTY, endpoint, prefix],
                                capture_output=True, text=True, timeout=90)
        assert client.returncode == 0, client.stderr
        seen = json.loads(client.stdout.splitlines()[-1])
        assert twin.wait(30) == 0
        summary = json.loads(twin.stdout.read())
    good = 2 * (1 + 50 * 10) + 50  # speed and torque: 1 + 10 per block each; 50 blocks
    assert summary["messages"]["rejected_by_reason"] == {
        "not_json": 1, "missing_field": 1, "wrong_type": 1, "not_finite": 1,
        "out_of_range": 1, "out_of_order": 1, "duplicate": 2, "oversized": 1}
    assert summary["messages"]["accepted"] == good
    assert summary["blocks"] == 50 and summary["samples"] == 5000
    status = seen["status"]
    assert status is not None and status["state"] in ("running", "stale_input")
    assert status["accepted"] + status["rejected"] >= good
    assert seen["states"] > 0
    # nothing accepted was lost: the twin's MCAP holds every good input once
    recorded = list(bm.read_samples(out, topics=["/drive/speed", "/drive/torque",
                                                 "/sensors/accel"]))
    assert len(recorded) == good


def test_plant_killed_then_restarted_twin_goes_stale_and_resumes(tracker_factory):
    prefix = "test/restart"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    plant_cmd = ("-m", "twin.cli", "plant", "--drive", str(RECORDING), "--prefix", prefix,
                 "--connect", endpoint)
    with bz.open_session(bz.make_config(listen=[endpoint])) as ts:
        status_sub = bz.PollingSubscriber(ts, f"{prefix}/twin/status")
        with _twin(ts, prefix, tracker_factory()) as (loop, _box):
            with _proc(*plant_cmd, "--speedup", "1") as first:
                _wait(lambda: loop.blocks > 30, 60, "the first plant's data")
                os.kill(first.pid, signal.SIGKILL)
                first.wait(10)
            _wait(lambda: loop.state == "stale_input", 5, "stale_input after SIGKILL")
            got = _drain_until(status_sub, lambda g: any(
                json.loads(p)["state"] == "stale_input" for _k, p in g), 5)
            assert any(json.loads(p)["state"] == "stale_input" for _k, p in got)
            blocks_before = loop.blocks
            with _proc(*plant_cmd, "--speedup", "8") as second:
                assert second.wait(60) == 0, second.stderr.read()
            _wait(lambda: loop.blocks == blocks_before + 400, 10, "the second drive")
            # it left again: the leave takes effect once the source is drained, a pass of
            # the loop after the last block (on a loaded CI machine, not at once)
            _wait(lambda: loop.state == "stale_input", 10, "stale_input after the second left")
            assert loop.restarts == 1 and loop.rejected == 0 and loop.blocks == blocks_before + 400
        status_sub.close()


def test_twin_killed_leaves_a_recoverable_mcap_and_restarts(tmp_path):
    prefix = "test/twinkill"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    out = tmp_path / "killed.mcap"
    twin_cmd = ("-m", "twin.cli", "run", "--listen", endpoint, "--prefix", prefix,
                "--estimator", "none")
    plant_cmd = ("-m", "twin.cli", "plant", "--drive", str(RECORDING), "--prefix", prefix,
                 "--connect", endpoint, "--speedup", "2", "--wait-s", "30")
    with _proc(*twin_cmd, "--mcap", str(out)) as twin, _proc(*plant_cmd) as plant:
        assert twin.stdout.readline().startswith("twin run: ready")
        with bz.open_session(bz.make_config(connect=[endpoint])) as ls:
            sub = bz.PollingSubscriber(ls, f"{prefix}/twin/status")
            _drain_until(sub, lambda g: any(json.loads(p)["t_ns"] > 1_000_000_000
                                            for _k, p in g), 60)
            sub.close()
        os.kill(twin.pid, signal.SIGKILL)
        twin.wait(10)
        plant.kill()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        samples = list(bm.read_samples(out))
    assert any(issubclass(w.category, bm.RecoveredFileWarning) for w in caught)
    states = [s for s in samples if isinstance(s, TwinState)]
    assert len(states) > 500
    blocks = [s for s in samples if isinstance(s, AccelBlock)]
    assert blocks and blocks[0].t0_ns == 100_000  # the first block covers (0, 10 ms]
    # a new twin on the same endpoint takes the next drive
    out2 = tmp_path / "again.mcap"
    with _proc(*twin_cmd, "--mcap", str(out2), "--exit-when-plant-leaves", "--json") as twin, \
            _proc(*plant_cmd[:-4], "--speedup", "8") as plant:
        assert twin.stdout.readline().startswith("twin run: ready")
        assert plant.wait(60) == 0, plant.stderr.read()
        assert twin.wait(30) == 0, twin.stderr.read()
        summary = json.loads(twin.stdout.read())
    assert summary["blocks"] == 400 and summary["messages"]["rejected"] == 0
    assert bm.is_finished(out2)


def test_replay_cli_is_repeatable_and_writes_its_files(tmp_path, capsys):
    results = []
    for i in range(2):
        args = ["replay", str(RECORDING), "--estimator", "none", "--json"]
        if i == 0:
            args += ["--mcap", str(tmp_path / "r.mcap"), "--rrd", str(tmp_path / "r.rrd")]
        assert cli_main(args) == 0
        results.append(json.loads(capsys.readouterr().out))
    for r in results:
        for k in ("wall_s", "processing_s", "realtime_factor", "sinks"):
            r.pop(k)
    assert results[0] == results[1]
    r = results[0]
    assert r["duration_s"] == pytest.approx(4.0)
    assert r["messages"] == {"accepted": 12403, "rejected": 0, "rejected_by_reason": {}}
    assert r["truth"]["bearing_clearance_m"] == pytest.approx(10e-6)
    assert set(r["estimate"]) >= {"center_distance_m", "center_distance_std_m",
                                  "bearing_clearance_m", "bearing_clearance_std_m"}
    assert r["error"]["center_distance_m"] == pytest.approx(
        r["estimate"]["center_distance_m"] - r["truth"]["center_distance_m"])
    assert len(list(bm.read_samples(tmp_path / "r.mcap", topics=["/twin/state"]))) == 4000
    assert (tmp_path / "r.rrd").stat().st_size > 0


def test_replay_of_a_missing_or_bad_file_is_a_clear_error(tmp_path, capsys):
    assert cli_main(["replay", str(tmp_path / "nope.mcap"), "--estimator", "none"]) == 2
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello")
    assert cli_main(["replay", str(bad), "--estimator", "none"]) == 2
    err = capsys.readouterr().err
    assert "nope.mcap" in err and "bad.mcap" in err


def test_demo_plays_the_shipped_recording_and_names_its_files(tmp_path):
    res = subprocess.run([sys.executable, "-m", "twin.cli", "demo", "--estimator", "none",
                          "--speedup", "4", "--out-dir", str(tmp_path)],
                         capture_output=True, text=True, timeout=110, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "12403 accepted, 0 rejected" in out
    assert f"rerun {tmp_path / 'twin_demo.rrd'}" in out and "Foxglove" in out
    assert bm.is_finished(tmp_path / "twin_demo.mcap")


def test_live_ukf_estimates_equal_the_replay_of_the_same_messages():
    """The virtual sensor over loopback Zenoh gives the estimates that a replay of the same
    messages gives, exactly (tolerance: none): the loop integrates a block only once its
    inputs are covered, and the UKF is deterministic given its inputs."""
    from twin.estimator import VirtualSensor

    params = song2025()
    wanted = ["drive/speed", "drive/torque", "sensors/accel"]
    items = list(bm.read_samples(RECORDING, end_ns=400_000_000, topics=wanted))
    first_torque = next(x for x in items if isinstance(x, TorqueSample))

    def sensor():
        return VirtualSensor.from_params(params, first_torque.input_torque_Nm,
                                         first_torque.load_torque_Nm)

    n_blocks = sum(isinstance(x, AccelBlock) for x in items)
    prefix = "test/ukf"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    sink = ListSink()
    with bz.open_session(bz.make_config(listen=[endpoint])) as ts, \
            bz.open_session(bz.make_config(connect=[endpoint])) as ps:
        with _twin(ts, prefix, sensor(), [sink]) as (loop, _box):
            pubs = {t: bz.Publisher(ps, f"{prefix}/{t}") for t in wanted}
            assert pubs["sensors/accel"].wait_for_subscribers(10)
            for x in items:
                pubs[x.TOPIC].put(codec.encode(x))
            _wait(lambda: loop.blocks == n_blocks, 60, f"{n_blocks} blocks")
        for p in pubs.values():
            p.close()
    replay = ListSink()
    TwinLoop(sensor(), [replay]).run(IterSource(items))
    assert len(sink.estimates) == len(replay.estimates) >= n_blocks
    assert sink.estimates == replay.estimates
    assert sink.states == replay.states


def _plant_into_twin(prefix: str, twin_args: tuple, plant_args: tuple, plant_timeout_s: float
                     ) -> tuple[dict, str]:
    """A ``twin run --exit-when-plant-leaves --json`` fed by a simulated constant-speed
    ``twin plant``, both processes over loopback: (the twin's summary, the plant's stdout)."""
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    with _proc("-m", "twin.cli", "run", "--listen", endpoint, "--prefix", prefix, *twin_args,
               "--exit-when-plant-leaves", "--json") as twin, \
            _proc("-m", "twin.cli", "plant", "--connect", endpoint, "--prefix", prefix,
                  "--profile", "constant", *plant_args) as plant:
        assert twin.stdout.readline().startswith("twin run: ready")
        assert plant.wait(plant_timeout_s) == 0, plant.stderr.read()
        assert twin.wait(plant_timeout_s / 2) == 0, twin.stderr.read()
        return json.loads(twin.stdout.read()), plant.stdout.read()


def test_live_plant_drive_is_in_the_rerun_log_whole(tmp_path):
    """The simulated plant numbers every message (``seq``); the twin's Rerun log must hold
    its whole drive all the same (``drive/seq`` once had no entity path: the Rerun sink of
    every live twin dropped everything it was given, counted as ``write_error``)."""
    from bridges.rerun_log import entity_for, read_series

    rrd = tmp_path / "live.rrd"
    summary, _said = _plant_into_twin(
        "test/liverrd", ("--estimator", "none", "--rrd", str(rrd)),
        ("--speed-rpm", "2000", "--duration-s", "1", "--speedup", "2", "--wait-s", "30"), 60)
    assert summary["blocks"] == 100 and summary["lost"]["messages"] == 0
    assert summary["sinks"]["rerun"]["dropped_by_reason"] == {}
    series = read_series(rrd)
    assert len(series["/drive/speed"][0]) == 1001 and "/drive/seq" not in series
    assert len(series[entity_for("truth/center_distance_m")][0]) == 1001


def test_a_plant_ahead_of_its_twin_stays_until_every_message_is_taken(tmp_path):
    """A plant at 10x real time into a UKF twin that manages about 2x: put() returns once a
    message is queued, so a plant that closed its session when done lost the messages still
    queued for the twin (89 accelerometer blocks of 37,203 messages at 4x), and no later
    message revealed their gap. The plant now stays until the twin's status accounts for
    all it sent, and the twin's books balance against the plant's count."""
    summary, said = _plant_into_twin(
        "test/ahead", (),
        ("--speed-rpm", "3500", "--duration-s", "10", "--speedup", "10", "--wait-s", "60"), 120)
    sent = int(said.split("sent ")[1].split(" messages")[0])
    assert sent == 10 * (3 * 1000 + 100) + 3  # speed, torque, truth at 1 kHz, 10 ms blocks
    c = summary
    taken = (c["messages"]["accepted"] + c["messages"]["rejected"] + c["shed"]["blocks"]
             + c["lost"]["messages"])
    assert taken == sent, (said, {k: c[k] for k in ("messages", "shed", "lost")})
    assert "waiting for the twin to take the last" in said  # it was behind, and said so
