"""``twin fleet``, ``twin status`` and batch replays, tested as deployed: real twin processes,
real Zenoh routers meshed on loopback (no scouting), real recordings."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bridges import zenoh_io as bz
from bridges.mcap_io import is_finished, read_raw
from twin.cli import main
from twin.cli.fleet_config import FleetConfigError, load_fleet, schema_text

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _twin(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "twin.cli", *args], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def _status_cli(endpoint: str) -> dict:
    """``twin status --json``, as a user runs it."""
    out = subprocess.run([sys.executable, "-m", "twin.cli", "status", "--json", "--connect",
                          endpoint, "--mode", "client", "--timeout-s", "2"], env=ENV,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)["assets"]


def _status(session) -> dict:
    """The same rows, from the code behind ``twin status``, over a session kept open (a
    process start a poll would be too slow for a loaded CI machine)."""
    from dataclasses import asdict

    from twin.cli.status import collect

    return {k: asdict(v) for k, v in collect(session, timeout_s=2.0).items()}


def _brief(rows: dict) -> dict:
    keys = ("twin_alive", "plant_alive", "state", "health", "lag_s", "estimate_t_ns")
    return {a: {k: r.get(k) for k in keys} for a, r in rows.items()}


def _wait(predicate, timeout_s: float, every_s: float = 0.5):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            return value
        time.sleep(every_s)


def _live(row: dict) -> bool:
    """Running, or behind and saying so with its lag: eight processes share the CI's two
    cores, and a UKF twin given a third of one cannot keep up."""
    return row.get("state") == "running" or (row.get("state") == "behind"
                                             and (row.get("lag_s") or 0) > 0.5)


def _stop(proc: subprocess.Popen, sig=signal.SIGTERM, timeout_s: float = 30.0) -> str:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def _fleet_file(tmp: Path, endpoint: str, assets: list[str], estimator: str = "none",
                extra: str = "") -> Path:
    lines = ["[zenoh]", f'connect = ["{endpoint}"]', 'mode = "client"', "",
             "[supervisor]", "backoff_initial_s = 0.3", "backoff_max_s = 2.0",
             "stop_timeout_s = 20", "", "[defaults]", f'estimator = "{estimator}"',
             'out_dir = "logs"', extra, ""]
    for a in assets:
        lines += ["[[asset]]", f'name = "{a}"', ""]
    path = tmp / "fleet.toml"
    path.write_text("\n".join(lines))
    return path


# --------------------------------------------------------------------------- the fleet file


def test_schema_file_is_the_one_the_code_checks_against():
    assert (ROOT / "docs" / "fleet.schema.json").read_text() == schema_text()


@pytest.mark.parametrize("body, message", [
    ('[[asset]]\nname = "a"\n', "give a config file or connect endpoints"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n', "'asset' is a required property"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a b"\n', "asset.0.name"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\nestimator = "kf"\n',
     "asset.0.estimator"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\nmcapp = true\n',
     "mcapp"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[defaults]\nestimater = "ukf"\n'
     '[[asset]]\nname = "a"\n', "estimater"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\n[[asset]]\nname = "a"\n',
     "used twice"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\nparameters = "x.json"\n',
     "no such file"),
    ('[zenoh]\nconfig = "missing.json5"\n[[asset]]\nname = "a"\n', "no such file"),
    ('[zenoh\n', "not valid TOML"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\n[asset.tuning]\n'
     'update_every_sample = 50\n', "asset.0.tuning: unknown estimator setting"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\n[asset.tuning]\n'
     'update_every_samples = 0\n', "asset.0.tuning: update_every_samples must be a positive"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\nestimator = "none"\n'
     '[asset.tuning]\nsigma_points = "merwe"\n', "asset.0.tuning: settings of the UKF"),
    ('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[supervisor]\nbackoff_initial_s = 5\n'
     'backoff_max_s = 1\n[[asset]]\nname = "a"\n', "backoff_max_s"),
])
def test_a_bad_fleet_file_is_one_line_naming_the_key(tmp_path, body, message, capsys):
    path = tmp_path / "f.toml"
    path.write_text(body)
    with pytest.raises(FleetConfigError, match=message):
        load_fleet(path)
    assert main(["fleet", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.split("'")[0] in err


def test_fleet_bounds_are_the_ones_twin_run_accepts():
    from twin.cli.fleet_config import FLEET_SCHEMA
    from twin.cli.run import STALE_AFTER_S, STATE_RATE_HZ

    settings = FLEET_SCHEMA["$defs"]["asset_settings"]["properties"]
    for name, (low, high) in (("state_rate_hz", STATE_RATE_HZ),
                              ("stale_after_s", STALE_AFTER_S)):
        assert (settings[name]["exclusiveMinimum"], settings[name]["maximum"]) == (low, high)


def test_fleet_file_defaults_and_paths(tmp_path):
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "a2.json").write_text("{}")
    path = tmp_path / "f.toml"
    path.write_text('[zenoh]\nconnect=["tcp/127.0.0.1:7447"]\nmode="client"\n'
                    '[defaults]\nestimator="none"\nout_dir="out"\n'
                    '[[asset]]\nname="a1"\n'
                    '[[asset]]\nname="a2"\nestimator="ukf"\nparameters="cal/a2.json"\n')
    fleet = load_fleet(path)
    a1, a2 = fleet.assets
    assert (a1.estimator, a2.estimator) == ("none", "ukf")
    assert a1.prefix == "gearbox/a1" and a1.directory == tmp_path / "out" / "a1"
    assert a2.parameters == str(tmp_path / "cal" / "a2.json")
    assert fleet.zenoh.args() == ["--connect", "tcp/127.0.0.1:7447", "--mode", "client"]


def test_an_assets_tuning_is_merged_over_the_defaults_and_passed_to_its_twin(tmp_path):
    from twin.cli.fleet import twin_command

    path = tmp_path / "f.toml"
    path.write_text('[zenoh]\nconnect=["tcp/127.0.0.1:7447"]\n'
                    '[defaults.tuning]\naccel_noise_std_m_per_s2 = 0.5\n'
                    'update_every_samples = 50\n'
                    '[[asset]]\nname="a1"\n'
                    '[[asset]]\nname="a2"\n[asset.tuning]\nupdate_every_samples = 20\n'
                    'sensor_gain = "estimate"\n'
                    '[[asset]]\nname="a3"\nestimator="none"\n')
    a1, a2, a3 = load_fleet(path).assets
    assert a1.tuning == ("update_every_samples=50", "accel_noise_std_m_per_s2=0.5")
    assert set(a2.tuning) == {"update_every_samples=20", "accel_noise_std_m_per_s2=0.5",
                              "sensor_gain=estimate"}
    assert a3.tuning == ()  # the defaults' settings are the UKF assets'
    cmd = twin_command(a2, load_fleet(path), "stamp")
    passed = [cmd[k + 1] for k, arg in enumerate(cmd) if arg == "--tuning"]
    assert set(passed) == set(a2.tuning)
    # and twin run takes them as given (the same parser and checks)
    from twin.cli import build_parser
    from twin.cli.common import load_tuning

    args = build_parser(only="run").parse_args(["run", *sum((["--tuning", p] for p in passed),
                                                            [])])
    tu = load_tuning(args)
    assert (tu.update_every_samples, tu.accel_noise_std_m_per_s2, tu.sensor_gain) == (
        20, 0.5, "estimate")


@pytest.mark.parametrize("asset, message", [
    ('extra_args = ["--bogus-flag"]', "its twin would not start: twin: error: unrecognized "
                                      "arguments: --bogus-flag"),
    ('extra_args = ["--state-rate-hz", "-3"]', "its twin would not start"),
    ('extra_args = ["--tuning", "update_every_sample=50"]', "unknown estimator setting"),
    ('estimator = "none"\nextra_args = ["--tuning", "update_every_samples=50"]',
     "do not apply to --estimator none"),
    ('out_dir = "a-file/logs"', "out_dir: cannot make"),
])
def test_a_twin_that_could_not_start_is_refused_before_any_starts(tmp_path, asset, message,
                                                                  capsys):
    # such a twin had exited with status 2 at every start, restarted with back-off for ever
    (tmp_path / "a-file").write_text("not a directory")
    path = tmp_path / "f.toml"
    path.write_text(f'[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "a"\n{asset}\n')
    for argv in (["fleet", str(path), "--check"], ["fleet", str(path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "asset 'a'" in err and message in err, err
    assert not (tmp_path / "fleet-logs").exists()


def test_a_refused_fleet_makes_no_directory(tmp_path, capsys):
    # the first asset is fine, the second would not start: nothing is made for either
    path = tmp_path / "f.toml"
    path.write_text('[zenoh]\nconnect=["tcp/127.0.0.1:1"]\n[[asset]]\nname = "good"\n'
                    '[[asset]]\nname = "bad"\nextra_args = ["--bogus-flag"]\n')
    assert main(["fleet", str(path)]) == 2
    assert "asset 'bad'" in capsys.readouterr().err
    assert not (tmp_path / "fleet-logs").exists()


@pytest.mark.parametrize("mode", ["peer", "client"])
def test_status_says_when_it_reached_nobody(mode):
    # peer: an empty table alone read as an empty fleet when the endpoint was wrong; client:
    # the query waited for its router for ever
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())  # nothing listens there
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "twin.cli", "status", "--json", "--connect",
                          endpoint, "--mode", mode, "--timeout-s", "1"], env=ENV,
                         capture_output=True, text=True, timeout=120)
    assert time.monotonic() - t0 < 60
    (line,) = out.stderr.strip().splitlines()
    if mode == "peer":
        assert out.returncode == 0 and json.loads(out.stdout)["assets"] == {}
        assert line.startswith("twin status: warning: not connected: ") and endpoint in line
    else:
        assert out.returncode == 2 and out.stdout == ""
        assert line.startswith("twin status: error: cannot open the Zenoh session"), line


def test_a_missing_or_odd_fleet_path_is_one_line(tmp_path, capsys):
    assert main(["fleet", str(tmp_path / "none.toml")]) == 2
    assert main(["fleet", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert "no such fleet file" in err[0] and "not a regular file" in err[1]


# --------------------------------------------------------------------------- supervision


def _supervisor_info(session, asset: str) -> dict | None:
    for reply in session.get(f"gearbox/{asset}/fleet/supervisor", timeout=1.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    return None


def test_a_crashed_twin_is_restarted_with_backoff_and_sigterm_finishes_every_file(tmp_path):
    port = bz.free_loopback_port()
    endpoint = bz.loopback_endpoint(port)
    fleet_path = _fleet_file(tmp_path, endpoint, ["solo"])
    with bz.run_router(endpoint), bz.open_session(
            bz.make_config(connect=endpoint, mode="client")) as session:
        fleet = _twin("fleet", str(fleet_path), cwd=tmp_path)
        try:
            info = _wait(lambda: (i := _supervisor_info(session, "solo")) and i["pid"] and i,
                         60)
            assert info and info["state"] == "running" and info["restarts"] == 0, info
            first_pid = info["pid"]
            _wait(lambda: list((tmp_path / "logs" / "solo").glob("*.mcap")), 30)
            os.kill(first_pid, signal.SIGKILL)  # a crash
            info = _wait(lambda: (i := _supervisor_info(session, "solo"))
                         and i["restarts"] == 1 and i["pid"] and i, 60)
            assert info and info["pid"] != first_pid and info["last_exit_code"] == -9, info
            # the restarted twin is a new process with its own files: wait for them
            _wait(lambda: len(list((tmp_path / "logs" / "solo").glob("*.mcap"))) == 2, 30)
            time.sleep(1.0)
        finally:
            out = _stop(fleet)
    assert fleet.returncode == 0, out
    assert "restart 1 in 0.3 s" in out and "1 restart in all" in out, out
    pieces = sorted((tmp_path / "logs" / "solo").glob("*.mcap"))
    assert len(pieces) == 2
    # the SIGKILLed twin's file is recoverable; the stopped one is finished
    assert is_finished(pieces[-1])
    with pytest.warns(UserWarning):
        list(read_raw(pieces[0]))


def test_sigint_stops_the_fleet_with_130(tmp_path):
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    fleet_path = _fleet_file(tmp_path, endpoint, ["x"])
    with bz.run_router(endpoint):
        fleet = _twin("fleet", str(fleet_path), cwd=tmp_path)
        _wait(lambda: list((tmp_path / "logs" / "x").glob("*.mcap")), 60)
        out = _stop(fleet, signal.SIGINT)
    assert fleet.returncode == 130, out


# --------------------------------------------------------------------------- as deployed


def test_three_assets_through_two_meshed_routers(tmp_path):
    """Plants on router A, twins (a fleet) on router B, A and B meshed router to router. The
    fleet view shows all three assets (one with the UKF, two open loop to spare the CI's two
    cores); a killed plant makes its asset stale, the others go on; SIGTERM stops the fleet
    with every file finished."""
    port_a, port_b = bz.free_loopback_port(), bz.free_loopback_port()
    ep_a, ep_b = bz.loopback_endpoint(port_a), bz.loopback_endpoint(port_b)
    assets = ["line-1", "line-2", "line-3"]
    fleet_path = _fleet_file(tmp_path, ep_b, assets, estimator="none")
    text = fleet_path.read_text().replace('name = "line-1"', 'name = "line-1"\nestimator = "ukf"')
    fleet_path.write_text(text)
    router_b = bz.make_config(listen=ep_b, connect=ep_a, mode="router")
    plants: dict[str, subprocess.Popen] = {}
    with bz.run_router(ep_a), bz.open_session(router_b), bz.open_session(
            bz.make_config(connect=ep_b, mode="client")) as viewer:
        fleet = _twin("fleet", str(fleet_path), cwd=tmp_path)
        try:
            for i, a in enumerate(assets):
                plants[a] = _twin("plant", "--prefix", f"gearbox/{a}", "--connect", ep_a,
                                  "--mode", "client", "--speed-rpm", "1000",
                                  "--duration-s", "120", "--seed", str(i),
                                  "--bearing-clearance-um", str(10 + 2 * i), "--wait-s", "180")

            def all_running():
                rows = _status(viewer)
                ok = all(a in rows and _live(rows[a]) and rows[a]["plant_alive"]
                         and rows[a]["center_distance_m"] is not None for a in assets)
                ok = ok and rows["line-1"]["bearing_clearance_m"] is not None
                return rows if ok else None

            rows = _wait(all_running, 240, every_s=1.0)
            assert rows, _brief(_status(viewer))
            for a in assets:
                r = rows[a]
                assert r["twin_alive"] and r["supervisor_state"] == "running"
                assert r["restarts"] == 0 and r["rejected"] == 0
                assert r["center_distance_m"] == pytest.approx(0.2001, abs=1e-3)
            ukf = rows["line-1"]
            assert ukf["health"] in ("ok", "degraded", "recovering")
            assert 0 < ukf["bearing_clearance_std_m"] < 1e-5
            plants["line-2"].kill()
            plants["line-2"].wait()

            def line_2_stale():
                rows = _status(viewer)
                r = rows.get("line-2", {})
                stale = r.get("state") == "stale_input" and not r.get("plant_alive")
                return rows if stale else None

            stale = _wait(line_2_stale, 60, every_s=1.0)
            assert stale, _brief(_status(viewer))

            def others_go_on():
                r = _status(viewer)
                newer = all((r.get(a, {}).get("status_t_ns") or 0) > rows[a]["status_t_ns"]
                            and _live(r[a]) for a in ("line-1", "line-3"))
                return r if newer else None

            assert _wait(others_go_on, 60, every_s=1.0), _brief(_status(viewer))
            cli = _status_cli(ep_b)  # the command shows what the code behind it sees
            assert set(cli) == set(assets)
            assert cli["line-2"]["state"] == "stale_input" and not cli["line-2"]["plant_alive"]
            assert cli["line-1"]["twin_alive"] and cli["line-3"]["twin_alive"]
        finally:
            for p in plants.values():
                _stop(p, timeout_s=10)
            out = _stop(fleet)
    assert fleet.returncode == 0, out
    for a in assets:
        files = list((tmp_path / "logs" / a).glob("*.mcap"))
        assert len(files) == 1 and is_finished(files[0]), (a, out)


# --------------------------------------------------------------------------- batch replays


@pytest.fixture(scope="module")
def short_drives(tmp_path_factory) -> list[Path]:
    d = tmp_path_factory.mktemp("drives")
    paths = []
    for i, (rpm, c) in enumerate(((1000, 10), (3500, 20), (2000, 15))):
        p = d / f"d{i}.mcap"
        assert main(["record", "--profile", "constant", "--speed-rpm", str(rpm),
                     "--duration-s", "0.4", "--bearing-clearance-um", str(c), "--seed", str(i),
                     "--settle-s", "0.1", "--out", str(p)]) == 0
        paths.append(p)
    return paths


def _replay_json(args: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-m", "twin.cli", "replay", *args, "--json"],
                         env=ENV, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def _comparable(d: dict) -> dict:
    return {k: d[k] for k in ("estimate", "truth", "messages", "blocks", "samples",
                              "estimates", "duration_s")}


def test_batch_replays_give_the_serial_estimates(short_drives, capsys):
    from twin.cli.batch import replay_task

    serial = [replay_task(str(p), {"estimator": "ukf"}) for p in short_drives]
    assert all(s["estimates"]["count"] > 10 for s in serial)
    assert len({s["estimates"]["sha256"] for s in serial}) == 3
    pooled = _replay_json([*map(str, short_drives), "--jobs", "2"])
    assert pooled["engine"] == "2 local processes"
    on_dask = _replay_json([*map(str, short_drives), "--jobs", "2", "--dask"])
    assert on_dask["engine"].startswith("a Dask LocalCluster")
    for batch in (pooled, on_dask):
        assert [d["file"] for d in batch["drives"]] == [str(p) for p in short_drives]
        assert [_comparable(d) for d in batch["drives"]] == [_comparable(s) for s in serial]
    # the one-drive command agrees with the task it is made of
    one = _replay_json([str(short_drives[0])])
    assert one["estimate"] == serial[0]["estimate"]


def test_batch_table_and_errors(short_drives, tmp_path, capsys):
    assert main(["replay", str(short_drives[0]), str(short_drives[1]), "--jobs", "1",
                 "--estimator", "none"]) == 0
    out = capsys.readouterr().out
    assert "2 drives on 1 local process" in out and "d0.mcap" in out and "d1.mcap" in out
    assert main(["replay", str(short_drives[0]), str(tmp_path / "nope.mcap")]) == 2
    assert main(["replay", str(short_drives[0]), str(short_drives[1]),
                 "--mcap", str(tmp_path / "x.mcap")]) == 2
    assert main(["replay", str(short_drives[0]), "--jobs", "0"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert "no such recording" in err[0] and "for one drive" in err[1] and "--jobs" in err[2]
