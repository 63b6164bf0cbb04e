"""Zenoh plumbing over loopback only: isolated configs, free ports, no test waits for ever."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import numpy as np
import pytest
import zenoh

from bridges import codec
from bridges import zenoh_io as bz
from twin.signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, Status, TorqueSample

pytestmark = pytest.mark.timeout(30)


def _drain_until(sub: bz.PollingSubscriber, n: int, timeout_s: float = 10.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        batch = sub.drain(256)
        got.extend(batch)
        if not batch:
            time.sleep(0.001)
    return got


@contextmanager
def _pair() -> Iterator[tuple[zenoh.Session, zenoh.Session, str]]:
    """Two isolated peers on a fresh loopback port: one listening, one connecting."""
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    with ExitStack() as stack:
        a = stack.enter_context(bz.open_session(bz.make_config(listen=[endpoint])))
        b = stack.enter_context(bz.open_session(bz.make_config(connect=[endpoint])))
        yield a, b, endpoint


@contextmanager
def _child(script: str, *args: str) -> Iterator[subprocess.Popen]:
    """A Python child process; killed at the end whatever happens."""
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            stream.close()  # type: ignore[union-attr]


def _wait_line(proc: subprocess.Popen, prefix: str, timeout_s: float = 10.0) -> str:
    """The child's first stdout line starting with ``prefix`` (read in a thread: no hang)."""
    box: list[str] = []

    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            if line.startswith(prefix):
                box.append(line)
                return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(timeout_s)
    if not box:
        proc.kill()
        raise AssertionError(f"child never printed {prefix!r}: {proc.stderr.read()}")  # type: ignore[union-attr]
    return box[0]


def _block(i: int) -> AccelBlock:
    rng = np.random.default_rng(i)
    return AccelBlock(i * 10_000_000, 10_000.0, ACCEL_CHANNELS, rng.normal(size=(100, 4)))


def _get(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


def test_isolated_config_binds_nothing_and_scouts_nobody():
    config = bz.make_config()
    assert _get(config, "mode") == "peer"
    assert _get(config, "scouting/multicast/enabled") is False
    assert _get(config, "scouting/gossip/enabled") is False
    assert _get(config, "listen/endpoints") == []
    assert _get(config, "connect/endpoints") == []
    assert _get(config, "connect/retry")["period_init_ms"] == 50
    with pytest.raises(ValueError):
        bz.make_config(mode="broker")
    with pytest.raises(ValueError):
        bz.make_config(listen=["127.0.0.1:7447"])


def test_config_file_then_only_explicit_overrides(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text(
        "{ mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:1'] },"
        " scouting: { multicast: { enabled: false } } }"
    )
    config = bz.make_config(path)
    assert _get(config, "mode") == "client"
    assert _get(config, "connect/endpoints") == ["tcp/127.0.0.1:1"]
    config = bz.make_config(path, connect=["tcp/127.0.0.1:2"], mode="peer")
    assert _get(config, "mode") == "peer"
    assert _get(config, "connect/endpoints") == ["tcp/127.0.0.1:2"]


def test_pub_sub_in_process_no_loss_with_back_pressure():
    """2000 blocks through a 64-deep FIFO: the publisher waits, nothing is lost or reordered."""
    n = 2000
    payloads = [codec.encode(_block(i)) for i in range(n)]
    key = codec.zenoh_key("test/inproc", AccelBlock)
    with _pair() as (a, b, _):
        sub = bz.PollingSubscriber(a, key, capacity=64)
        pub = bz.Publisher(b, key)
        assert pub.wait_for_subscribers(5.0)
        done = threading.Event()

        def send() -> None:
            for p in payloads:
                pub.put(p)
            done.set()

        sender = threading.Thread(target=send, daemon=True)
        sender.start()
        got = _drain_until(sub, n)
        sender.join(5.0)
        assert done.is_set()
        assert len(got) == n
        assert all(k == key for k, _ in got)
        decoded = [codec.decode(AccelBlock, p) for _, p in got]
        assert [d.t0_ns for d in decoded] == [i * 10_000_000 for i in range(n)]
        assert np.array_equal(decoded[-1].samples, _block(n - 1).samples)
        assert sub.drain() == []
        sub.close()
        pub.close()
        sub.close()  # idempotent
        assert sub.drain() == []


def test_drain_never_blocks_and_respects_max():
    with _pair() as (a, b, _):
        sub = bz.PollingSubscriber(a, "test/drain/**")
        t = time.perf_counter()
        assert sub.drain() == []
        assert time.perf_counter() - t < 0.05
        pub = bz.Publisher(b, "test/drain/x")
        assert pub.wait_for_subscribers(5.0)
        for i in range(10):
            pub.put(codec.encode(SpeedSample(i, 100.0)))
        deadline = time.monotonic() + 5.0
        part: list = []
        while not part and time.monotonic() < deadline:
            part = sub.drain(3)
        assert 1 <= len(part) <= 3
        rest = part + _drain_until(sub, 10 - len(part))
        assert [codec.decode(SpeedSample, p).t_ns for _, p in rest] == list(range(10))
        sub.close()
        pub.close()


def test_status_publisher_drops_data_publishers_block():
    with _pair() as (a, _, _):
        data = bz.Publisher(a, "test/cc/data")
        status = bz.Publisher(a, codec.zenoh_key("test/cc", Status), block=False)
        assert data._pub.congestion_control == zenoh.CongestionControl.BLOCK
        assert status._pub.congestion_control == zenoh.CongestionControl.DROP
        assert data.matching is False
        data.close()
        status.close()


PUBLISHER_SCRIPT = """
    import sys
    from bridges import codec
    from bridges import zenoh_io as bz
    from twin.signals import SpeedSample

    endpoint, n = sys.argv[1], int(sys.argv[2])
    key = codec.zenoh_key("test/procs", SpeedSample)
    with bz.open_session(bz.make_config(connect=[endpoint])) as session:
        pub = bz.Publisher(session, key)
        print("ready", flush=True)
        assert pub.wait_for_subscribers(10.0)
        for i in range(n):
            pub.put(codec.encode(SpeedSample(i * 1_000_000, 1000.0 + i * 0.001)))
        print("sent", flush=True)
        sys.stdin.read()  # stay until the test has everything
        pub.close()
"""


def test_pub_sub_across_processes():
    n = 2000
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    key = codec.zenoh_key("test/procs", SpeedSample)
    with bz.open_session(bz.make_config(listen=[endpoint])) as session:
        sub = bz.PollingSubscriber(session, key)
        with _child(PUBLISHER_SCRIPT, endpoint, str(n)) as proc:
            got = _drain_until(sub, n)
            proc.stdin.close()  # type: ignore[union-attr]
            assert proc.wait(10) == 0, proc.stderr.read()  # type: ignore[union-attr]
        samples = [codec.decode(SpeedSample, p) for _, p in got]
        assert [s.t_ns for s in samples] == [i * 1_000_000 for i in range(n)]
        assert samples[7].speed_rpm == 1000.0 + 7 * 0.001
        sub.close()


def test_through_a_router_with_clients():
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    router = subprocess.Popen(
        [sys.executable, "-m", "bridges.zenoh_io", "--router", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_line(router, "router ")
        key = codec.zenoh_key("test/router", AccelBlock)
        client = bz.make_config(connect=[endpoint], mode="client")
        with bz.open_session(client) as c1, bz.open_session(client) as c2:
            sub = bz.PollingSubscriber(c1, key, capacity=32)
            pub = bz.Publisher(c2, key)
            assert pub.wait_for_subscribers(5.0)
            n = 500
            sender = threading.Thread(
                target=lambda: [pub.put(codec.encode(_block(i))) for i in range(n)], daemon=True
            )
            sender.start()
            got = _drain_until(sub, n)
            sender.join(5.0)
            assert [codec.decode(AccelBlock, p).t0_ns for _, p in got] == [
                i * 10_000_000 for i in range(n)
            ]
            sub.close()
            pub.close()
        router.send_signal(signal.SIGTERM)
        assert router.wait(10) == 0
    finally:
        if router.poll() is None:
            router.kill()
        router.communicate(timeout=10)


def test_in_process_router():
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    with bz.run_router(endpoint) as router:
        client = bz.make_config(connect=[endpoint], mode="client")
        with bz.open_session(client) as c1, bz.open_session(client) as c2:
            sub = bz.PollingSubscriber(c1, "test/r2/x")
            pub = bz.Publisher(c2, "test/r2/x")
            assert pub.wait_for_subscribers(5.0)
            pub.put(b"{}")
            assert _drain_until(sub, 1) == [("test/r2/x", b"{}")]
            assert len(router.info.peers_zid()) + len(c1.info.routers_zid()) >= 1
            sub.close()
            pub.close()


TOKEN_SCRIPT = """
    import sys, time
    from bridges import zenoh_io as bz

    endpoint, key = sys.argv[1], sys.argv[2]
    with bz.open_session(bz.make_config(connect=[endpoint])) as session:
        token = bz.declare_liveliness_token(session, key)
        print("alive", flush=True)
        time.sleep(60)
"""


def test_liveliness_leave_when_the_publisher_is_killed():
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    key = bz.alive_key("test/live", "plant")
    assert key == "test/live/alive/plant"
    with bz.open_session(bz.make_config(listen=[endpoint])) as session:
        watcher = bz.LivelinessWatcher(session, "test/live/alive/*")
        own = bz.declare_liveliness_token(session, bz.alive_key("test/live", "twin"))
        with _child(TOKEN_SCRIPT, endpoint, key) as proc:
            _wait_line(proc, "alive")
            assert watcher.wait_for("join", key, 5.0)
            assert key in watcher.alive
            os.kill(proc.pid, signal.SIGKILL)
            t = time.monotonic()
            assert watcher.wait_for("leave", key, 5.0)
            print(f"leave seen {1e3 * (time.monotonic() - t):.1f} ms after SIGKILL")
        assert key not in watcher.alive
        own.undeclare()
        watcher.close()


def test_liveliness_initial_query_and_events():
    with _pair() as (a, b, _):
        early = bz.declare_liveliness_token(b, "test/lq/alive/early")
        time.sleep(0.2)
        watcher = bz.LivelinessWatcher(a, "test/lq/alive/*")
        assert watcher.wait_for("join", "test/lq/alive/early", 5.0)
        late = bz.declare_liveliness_token(b, "test/lq/alive/late")
        assert watcher.wait_for("join", "test/lq/alive/late", 5.0)
        early.undeclare()
        assert watcher.wait_for("leave", "test/lq/alive/early", 5.0)
        assert watcher.alive == {"test/lq/alive/late"}
        events = watcher.poll()
        assert all(e.kind in ("join", "leave") for e in events)
        late.undeclare()
        watcher.close()
        assert watcher.poll() == []
    with pytest.raises(ValueError):
        bz.alive_key("p", "a/b")


def test_isolation_between_pairs():
    """An isolated session sees no traffic from another isolated pair on the same host."""
    key = "test/isolation/x"
    with _pair() as (a1, b1, _), _pair() as (a2, _b2, _):
        with bz.open_session(bz.make_config()) as lone:
            inside = bz.PollingSubscriber(a1, key)
            other_pair = bz.PollingSubscriber(a2, key)
            loner = bz.PollingSubscriber(lone, key)
            pub = bz.Publisher(b1, key)
            assert pub.wait_for_subscribers(5.0)
            for i in range(50):
                pub.put(json.dumps({"i": i}).encode())
            assert len(_drain_until(inside, 50)) == 50
            time.sleep(0.3)
            assert other_pair.drain() == []
            assert loner.drain() == []
            assert lone.info.peers_zid() == []
            for s in (inside, other_pair, loner):
                s.close()
            pub.close()


def test_the_protocol_documents_example_feeds_valid_messages():
    """The plain-zenoh example in docs/protocol.md runs and every message it sends decodes."""
    doc = (Path(__file__).resolve().parents[2] / "docs" / "protocol.md").read_text()
    section = doc.split("## Feeding the twin", 1)[1]
    example = section.split("```python\n", 1)[1].split("```", 1)[0]
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    prefix = codec.DEFAULT_PREFIX
    with bz.open_session(bz.make_config(listen=[endpoint])) as session:
        sub = bz.PollingSubscriber(session, f"{prefix}/**")
        watcher = bz.LivelinessWatcher(session, f"{prefix}/alive/*")
        with _child(example, endpoint, "0.3") as proc:
            assert watcher.wait_for("join", bz.alive_key(prefix, "plant"), 10.0)
            assert proc.wait(15) == 0, proc.stderr.read()  # type: ignore[union-attr]
        got = _drain_until(sub, 90, timeout_s=5.0)
        counts: dict[type, int] = {}
        for key, payload in got:
            kind = codec.kind_for_key(prefix, key)
            sample = codec.decode(kind, payload)
            counts[kind] = counts.get(kind, 0) + 1
            if kind is AccelBlock:
                assert sample.samples.shape == (100, 4)
        assert counts == {SpeedSample: 30, TorqueSample: 30, AccelBlock: 30}
        assert watcher.wait_for("leave", bz.alive_key(prefix, "plant"), 5.0)
        sub.close()
        watcher.close()


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sent", ["nothing", "speed and torque only"])
def test_twin_run_exits_when_a_plant_leaves_before_any_accelerometer_data(sent, capsys):
    """``--exit-when-plant-leaves`` fires on the plant's liveliness, not only on data: a plant
    that announces itself and leaves having sent no accelerometer block ends the run."""
    from twin.cli import main

    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    prefix = "test/leaves"
    box: list[int] = []
    twin = threading.Thread(target=lambda: box.append(main([
        "run", "--listen", endpoint, "--prefix", prefix, "--estimator", "none",
        "--exit-when-plant-leaves", "--duration-s", "90", "--stale-after-s", "0.2"])),
        daemon=True)
    twin.start()
    with bz.open_session(bz.make_config(connect=[endpoint])) as plant:
        speed = bz.Publisher(plant, f"{prefix}/drive/speed")
        torque = bz.Publisher(plant, f"{prefix}/drive/torque")
        assert bz.Publisher(plant, f"{prefix}/sensors/accel").wait_for_subscribers(60)
        token = bz.declare_liveliness_token(plant, bz.alive_key(prefix, "plant"))
        time.sleep(0.3)
        if sent != "nothing":
            for k in range(5):
                speed.put(codec.encode(SpeedSample(k * 1_000_000, 1000.0)))
                torque.put(codec.encode(TorqueSample(k * 1_000_000, 300.0, 300.0)))
        time.sleep(0.3)
        t_left = time.monotonic()
        token.undeclare()
        twin.join(20)
        assert not twin.is_alive(), "the twin did not notice the plant leaving"
    assert box == [0]
    assert time.monotonic() - t_left < 10
    out = capsys.readouterr().out
    accepted = 0 if sent == "nothing" else 10
    assert f"{accepted} messages accepted" in out


@pytest.mark.timeout(120)
def test_zenoh_log_goes_to_stderr_and_json_output_stays_clean(tmp_path):
    """With RUST_LOG set, Zenoh's whole log reaches stderr, and the command's own standard
    output (here ``twin run --json``) is still exactly its ready line and its JSON: the log,
    which Zenoh writes to descriptor 1, is taken off it."""
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    env = dict(os.environ, RUST_LOG="debug")
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2]) + os.pathsep + \
        env.get("PYTHONPATH", "")
    proc = subprocess.run(
        [sys.executable, "-m", "twin.cli", "run", "--listen", endpoint, "--estimator", "none",
         "--duration-s", "0.5", "--json"], env=env, capture_output=True, text=True, timeout=100)
    assert proc.returncode == 0, proc.stderr
    ready, _, rest = proc.stdout.partition("\n")
    assert ready.startswith(f"twin run: ready, listening on {endpoint}")
    summary = json.loads(rest)  # nothing but the ready line and the JSON on stdout
    assert summary["messages"]["accepted"] == 0
    zenoh_lines = [line for line in proc.stderr.splitlines() if line.startswith("zenoh: ")]
    assert any("DEBUG" in line for line in zenoh_lines)
    assert any(f"Zenoh can be reached at: {endpoint}" in line for line in zenoh_lines)
