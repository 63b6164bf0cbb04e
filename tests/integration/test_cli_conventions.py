"""Command-line conventions of every ``twin`` command: unusable output paths and absurd
numbers are one-line errors with exit status 2 before any work, SIGINT ends a live command
cleanly with 130, and -v / --quiet are accepted everywhere and do what they say."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from bridges import zenoh_io as bz
from twin.cli import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[2]
RECORDING = str(ROOT / "recordings" / "constant_1000rpm_10um.mcap")

pytestmark = pytest.mark.timeout(120)


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    """``twin ARGV`` in this process: (exit status, stdout, stderr)."""
    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    out, err = capsys.readouterr()
    return int(rc), out, err


def assert_one_line_error(rc: int, err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error" in lines[0], err
    for needle in needles:
        assert needle in lines[0], (needle, err)


# The commands that write files, with the option that names the file (minimal runs otherwise).
WRITERS = {
    "tvms --plot": ("tvms", "--plot", "{path}.png"),
    "simulate --mcap": ("simulate", "--duration-s", "0.01", "--settle-s", "0", "--mcap",
                        "{path}.mcap"),
    "simulate --rrd": ("simulate", "--duration-s", "0.01", "--settle-s", "0", "--rrd",
                       "{path}.rrd"),
    "run --mcap": ("run", "--estimator", "none", "--listen", "tcp/127.0.0.1:9", "--mcap",
                   "{path}.mcap"),
    "run --rrd": ("run", "--estimator", "none", "--listen", "tcp/127.0.0.1:9", "--rrd",
                  "{path}.rrd"),
    "record --out": ("record", "--profile", "constant", "--speed-rpm", "1000", "--duration-s",
                     "0.01", "--out", "{path}.mcap"),
    "replay --mcap": ("replay", RECORDING, "--estimator", "none", "--mcap", "{path}.mcap"),
}


def _argv(spec: tuple[str, ...], path: str) -> list[str]:
    return [a.replace("{path}", path) for a in spec]


@pytest.mark.parametrize("name", WRITERS)
def test_output_in_a_missing_directory(name, tmp_path, capsys):
    missing = tmp_path / "no" / "such" / "dir"
    rc, _out, err = run_cli(capsys, *_argv(WRITERS[name], str(missing / "x")))
    # replay opens its files after loading the recording (cli/replay.py), in its own words
    needle = "cannot open an output file" if name.startswith("replay") else "does not exist"
    assert_one_line_error(rc, err, needle)
    assert not (tmp_path / "no").exists()


def _unwritable_file(tmp_path: Path) -> str:
    """A path that cannot be opened for writing, even by root."""
    if os.geteuid() == 0:
        return "/proc/version"  # procfs: no write for anyone
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    return str(locked / "x")


@pytest.mark.parametrize("name", [n for n in WRITERS if not n.startswith(("record", "replay"))])
def test_unwritable_output_file(name, tmp_path, capsys):
    target = _unwritable_file(tmp_path)
    spec = tuple(a.replace("{path}.png", "{path}").replace("{path}.mcap", "{path}")
                 .replace("{path}.rrd", "{path}") for a in WRITERS[name])
    rc, _out, err = run_cli(capsys, *_argv(spec, target))
    assert_one_line_error(rc, err, "cannot write")


@pytest.mark.parametrize("name", [n for n in WRITERS if not n.startswith(("record", "replay"))])
def test_a_directory_given_as_the_output_file(name, tmp_path, capsys):
    spec = tuple(a.replace("{path}.png", "{path}").replace("{path}.mcap", "{path}")
                 .replace("{path}.rrd", "{path}") for a in WRITERS[name])
    rc, _out, err = run_cli(capsys, *_argv(spec, str(tmp_path)))
    assert_one_line_error(rc, err, "is a directory")


def test_demo_output_directory_under_a_missing_directory(tmp_path, capsys):
    rc, _out, err = run_cli(capsys, "demo", "--out-dir", str(tmp_path / "no" / "out"))
    assert_one_line_error(rc, err, "does not exist")


def test_demo_with_a_missing_recording_is_an_error(tmp_path, capsys):
    missing = str(tmp_path / "missing.mcap")
    rc, _out, err = run_cli(capsys, "demo", "--recording", missing, "--out-dir",
                            str(tmp_path / "out"))
    assert_one_line_error(rc, err, "not found", "missing.mcap")
    assert not (tmp_path / "out").exists()  # nothing started


ABSURD = {  # name -> (argv, the option the error must name)
    "simulate duration": (("simulate", "--duration-s", "1e9"), "--duration-s"),
    "simulate rate": (("simulate", "--sample-rate-hz", "1e12"), "--sample-rate-hz"),
    "simulate settle": (("simulate", "--settle-s", "1e9"), "--settle-s"),
    "simulate settle inf": (("simulate", "--settle-s", "inf"), "--settle-s"),
    "simulate step": (("simulate", "--max-step-us", "1e-300"), "--max-step-us"),
    "simulate samples": (("simulate", "--duration-s", "3000", "--sample-rate-hz", "1e6"),
                         "--sample-rate-hz"),
    "simulate clearance": (("simulate", "--bearing-clearance-um", "1e300"),
                           "--bearing-clearance-um"),
    "run state rate": (("run", "--state-rate-hz", "1e-300"), "--state-rate-hz"),
    "run state rate nan": (("run", "--state-rate-hz", "nan"), "--state-rate-hz"),
    "run stale": (("run", "--stale-after-s", "1e300"), "--stale-after-s"),
    "tvms centre distance": (("tvms", "--center-distance-mm", "1e300"),
                             "--center-distance-mm"),
    "plant speedup": (("plant", "--speedup", "1e-300"), "--speedup"),
    "demo speedup": (("demo", "--speedup", "1e300"), "--speedup"),
}


@pytest.mark.parametrize("name", ABSURD)
def test_absurd_numbers_are_one_line_errors(name, capsys):
    argv, option = ABSURD[name]
    t0 = time.monotonic()
    rc, _out, err = run_cli(capsys, *argv)
    assert_one_line_error(rc, err, option)
    assert time.monotonic() - t0 < 10  # refused up front, not after a long computation


def test_bounds_are_in_the_help(capsys):
    for command, needles in (("simulate", ("3600", "[0, 60]", "1e+06")),
                             ("run", ("(0.01, 10000] Hz",))):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        for needle in needles:
            assert needle in out, (command, needle)


# --------------------------------------------------------------------------- -v and --quiet

# the least each command needs to parse
MINIMAL = {
    "tvms": [], "simulate": [], "inspect": ["x.mcap"], "study": ["paper", "--out", "d"],
    "plant": [], "run": [], "replay": ["x.mcap"], "demo": [], "fleet": ["fleet.toml"],
    "status": [],
    "calibrate": ["x.mcap", "--known-clearance-um", "10", "--out", "p.json"],
    "record": ["--profile", "constant", "--speed-rpm", "1000", "--duration-s", "1", "--out",
               "x.mcap"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("flag", ["-v", "--verbose", "-q", "--quiet"])
def test_every_command_takes_verbose_and_quiet(command, flag):
    parser = build_parser()
    args = parser.parse_args([command, *MINIMAL[command], flag])
    key = "verbose" if flag in ("-v", "--verbose") else "quiet"
    assert getattr(args, key) is True
    other = "quiet" if key == "verbose" else "verbose"
    assert not getattr(args, other, False)


def test_study_takes_them_before_or_after_its_subcommand():
    parser = build_parser()
    assert parser.parse_args(["study", "-v", "paper", "--out", "d"]).verbose is True
    assert parser.parse_args(["study", "paper", "--out", "d", "-q"]).quiet is True


def test_quiet_prints_nothing_but_errors_and_keeps_json(capsys):
    rc, out, err = run_cli(capsys, "tvms", "--quiet")
    assert rc == 0 and out == "" and err == ""
    rc, out, _err = run_cli(capsys, "tvms", "--quiet", "--json")
    assert rc == 0 and '"contact_ratio"' in out
    rc, out, _err = run_cli(capsys, "tvms", "-v")
    assert rc == 0 and "contact ratio" in out
    rc, _out, err = run_cli(capsys, "tvms", "-v", "-q")
    assert_one_line_error(rc, err, "exclude")


def test_long_running_commands_state_sigint_in_their_help(capsys):
    for command in ("simulate", "record", "plant", "run", "replay", "demo"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        assert "SIGINT" in out and "130" in out, command


# --------------------------------------------------------------------------- SIGINT


def _child(*argv: str) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen([sys.executable, "-m", "twin.cli", *argv], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_line(proc: subprocess.Popen, pattern: str, timeout_s: float) -> str:
    box: list[str] = []

    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            box.append(line)
            if re.search(pattern, line):
                return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(timeout_s)
    assert box and re.search(pattern, box[-1]), f"no {pattern!r} in {box}"
    return box[-1]


@pytest.mark.parametrize(("command", "sig", "status"), [
    ("run", signal.SIGINT, 130), ("run", signal.SIGTERM, 143), ("plant", signal.SIGINT, 130)])
def test_a_signal_stops_a_live_command_cleanly_with_128_plus_its_number(command, sig, status,
                                                                        tmp_path):
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    if command == "run":
        proc = _child("run", "--listen", endpoint, "--estimator", "none", "--mcap",
                      str(tmp_path / "twin.mcap"))
        ready = r"twin run: ready"
    else:  # a plant waiting for a twin that never comes
        proc = _child("plant", "--connect", endpoint, "--duration-s", "1", "--wait-s", "100")
        ready = r"waiting for a twin"
    try:
        line = _wait_line(proc, ready, timeout_s=90)
        if command == "run":
            assert endpoint in line
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == status, err
    assert "Traceback" not in err
    if command == "run":
        assert "twin run: stopped" in out
        with open(tmp_path / "twin.mcap", "rb") as f:  # finished: summary and footer written
            assert make_reader(f).get_summary() is not None


def test_a_reader_that_leaves_the_pipe_gets_no_traceback(tmp_path):
    # `twin inspect FILE --json | head`: the reader is gone before the summary is written
    rec = Path(__file__).resolve().parents[2] / "recordings" / "constant_1000rpm_10um.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "inspect", str(rec), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 141, err
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err


@pytest.mark.parametrize("command", ["run", "plant"])
def test_a_client_waiting_for_its_router_says_so_and_stops_on_sigint(command):
    # zenoh.open blocks a client until its router answers, out of the reach of signals:
    # the command said nothing and Ctrl-C did not stop it (SIGKILL did)
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())  # no router there
    extra = ["--estimator", "none"] if command == "run" else ["--duration-s", "1"]
    proc = _child(command, "--mode", "client", "--connect", endpoint, *extra)
    said: list[str] = []

    def read() -> None:
        for line in proc.stderr:  # type: ignore[union-attr]
            said.append(line)
            if "waiting for a Zenoh router" in line:
                return

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        reader.join(90)
        assert said and f"twin {command}: waiting for a Zenoh router at {endpoint}" in said[-1]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and f"twin {command}: interrupted" in err
    assert "DEBUG" not in out  # the session left opening keeps logging: not to stdout


@pytest.mark.parametrize("command", ["run", "demo", "status"])
def test_a_taken_rerun_port_is_one_line_before_anything_starts(command, capsys):
    # Rerun's server had only logged errors from its own thread, and the command ran on
    import socket

    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        extra = ["--watch"] if command == "status" else []
        with pytest.raises(SystemExit) as stop:
            main([command, "--rerun-serve", str(port), *extra])
        assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"127.0.0.1:{port} is not free" in err[0], err
    for bad in ("0", "65536", "http"):
        with pytest.raises(SystemExit):
            main([command, "--rerun-serve", bad])
        assert "--rerun-serve" in capsys.readouterr().err
