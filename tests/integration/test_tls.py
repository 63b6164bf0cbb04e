"""Secure Zenoh on loopback: the shipped example configs (docs/zenoh) load, a plant reaches
the twin over TLS with a user and password, and refused connections are named by both sides
(plain TCP to the TLS listener, a wrong password, a CA the plant does not trust).

The certificates come from a throw-away CA made here with ``cryptography``; every endpoint
is a fresh port on 127.0.0.1, every process is bounded in time and killed at the end.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from bridges import zenoh_io as bz
from bridges import zenoh_log

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs" / "zenoh"
SHIPPED = sorted(DOCS.glob("*.json5"))

pytestmark = pytest.mark.timeout(180)


# --------------------------------------------------------------------------- throw-away PKI


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(key, path: Path) -> None:
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                       serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))


def _write_cert(cert: x509.Certificate, path: Path) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def _ca(cn: str):
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(_name(cn))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return key, cert


def _leaf(ca_key, ca_cert: x509.Certificate, cn: str):
    """A certificate for 127.0.0.1 and localhost, good for a server and a client."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    san = x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                       x509.IPAddress(ipaddress.ip_address("127.0.0.1"))])
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(san, critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    return key, cert


def make_pki(d: Path) -> dict[str, str]:
    """ca.pem, twin.pem/.key and plant.pem/.key signed by it, and an unrelated other_ca.pem."""
    d.mkdir(parents=True, exist_ok=True)
    ca_key, ca_cert = _ca("gear-twin throw-away CA")
    _write_cert(ca_cert, d / "ca.pem")
    for who in ("twin", "plant"):
        key, cert = _leaf(ca_key, ca_cert, who)
        _write_cert(cert, d / f"{who}.pem")
        _write_key(key, d / f"{who}.key")
    _write_cert(_ca("some other CA")[1], d / "other_ca.pem")
    return {p.stem if p.suffix == ".pem" else p.name: str(p) for p in d.iterdir()}


# --------------------------------------------------------------------------- configs


def shipped(name: str, **overrides) -> zenoh.Config:
    """A config of docs/zenoh with some keys replaced (``a__b`` for ``a/b``)."""
    config = zenoh.Config.from_file(str(DOCS / name))
    for key, value in overrides.items():
        config.insert_json5(key.replace("__", "/"), json.dumps(value))
    return config


def write(config: zenoh.Config, path: Path) -> str:
    path.write_text(str(config))  # the config as JSON, which is JSON5 too
    return str(path)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_configs_load_and_stay_isolated(path):
    config = zenoh.Config.from_file(str(path))  # unknown keys or values are errors here
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    endpoints = bz.config_endpoints(config, "listen") + bz.config_endpoints(config, "connect")
    assert endpoints and all("127.0.0.1" in e for e in endpoints)
    if "tls" in path.name:
        assert all(e.startswith("tls/") for e in endpoints)
        assert json.loads(config.get_json("transport/link/tls/root_ca_certificate"))
    if path.name.startswith("acl"):
        acl = json.loads(config.get_json("access_control"))
        assert acl["enabled"] and acl["default_permission"] == "deny"
        keys = [k for rule in acl["rules"] for k in rule["key_exprs"]]
        assert keys and all(k.startswith("gearbox/demo/") for k in keys)


def test_the_users_of_the_examples_are_in_the_example_dictionary():
    users = dict(line.split(":", 1) for line in
                 (DOCS / "credentials.txt").read_text().split())
    for name in ("usrpwd-plant.json5", "usrpwd-twin.json5", "acl-twin.json5"):
        config = zenoh.Config.from_file(str(DOCS / name))
        user = json.loads(config.get_json("transport/auth/usrpwd/user"))
        assert users[user] == json.loads(config.get_json("transport/auth/usrpwd/password"))


def test_explain_names_the_reasons_zenoh_logs():
    """Zenoh's own wording, as version 1.10 logs it, becomes a named reason."""
    cases = {
        "Can not create a new TLS link bound to IpAddress(..): invalid peer certificate: "
        "UnknownIssuer at /root/x.rs:378.": "unknown CA",
        "received fatal alert: UnknownCA. Hint: increase the system open file limit.":
            "unknown CA",
        "received corrupt message of type InvalidContentType. Hint: ...": "plain TCP",
        "Read error on TCP link 127.0.0.1:1 => 127.0.0.1:2: early eof at /x.rs:163.": "TLS",
        "[127.0.0.1:7999: Connection refused (os error 111) at /x.rs:105.]": "connection refused",
        "Received a close message (reason GENERIC) in response to an OpenSyn on: ...":
            "authentication refused",
    }
    for raw, named in cases.items():
        assert named in zenoh_log.explain(raw), raw
    unknown = "something new at /root/.cargo/src/lib.rs:12."
    assert zenoh_log.explain(unknown) == "something new"


def test_diagnosis_from_log_lines():
    d = zenoh_log.Diagnosis()
    lines = [
        "2026-12-16T15:44:05Z DEBUG net-0 ThreadId(03) zenoh::net::runtime::orchestrator: "
        "Try to connect: tls/127.0.0.1:7811: global timeout: 1s",
        "2026-12-16T15:44:05Z DEBUG net-0 ThreadId(03) zenoh::net::runtime::orchestrator: "
        "Unable to connect to configured peer tls/127.0.0.1:7811! Can not create a new TLS "
        "link: invalid peer certificate: UnknownIssuer at /r/unicast.rs:378.. Retry in 1s.",
        "2026-12-16T15:44:06Z DEBUG net-0 ThreadId(03) zenoh::net::runtime::orchestrator: "
        "Try to connect: tcp/127.0.0.1:7812: global timeout: 1s",
        "2026-12-16T15:44:01Z  INFO ThreadId(01) zenoh::net::runtime::orchestrator: Zenoh can "
        "be reached at: tls/127.0.0.1:7811",
        "2026-12-16T15:44:07Z DEBUG acc-0 ThreadId(05) zenoh_link_tcp::unicast: Accepted TCP "
        "connection on 127.0.0.1:7812: 127.0.0.1:37816",
        "2026-12-16T15:44:07Z DEBUG acc-0 ThreadId(05) zenoh_link_tcp::unicast: Accepted TCP "
        "connection on 127.0.0.1:7812: 127.0.0.1:37900",
        "not a log line",
    ]
    for line in lines:
        rec = zenoh_log.parse_line(line)
        if rec is not None:
            d.observe(rec, now=0.0)
    assert zenoh_log.parse_line("not a log line") is None
    assert "unknown CA" in d.connect_failure(["tls/127.0.0.1:7811"])
    assert "authentication refused" in d.connect_failure(["tcp/127.0.0.1:7812"])
    assert d.connect_failure(["tcp/127.0.0.1:9"]) is None
    assert d.listening() == ["tls/127.0.0.1:7811"]
    # the link from :37900 became a session, the one from :37816 never did
    assert d.take_refusals(connected={"127.0.0.1:37900"}, now=0.5) == []
    refused = d.take_refusals(connected={"127.0.0.1:37900"}, now=5.0)
    assert len(refused) == 1 and refused[0][1] == 1
    assert "authentication refused" in refused[0][0]


# --------------------------------------------------------------------------- live, over TLS


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("RUST_LOG", None)  # the twin chooses what Zenoh logs, to explain refusals
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _twin(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "twin.cli", *args], cwd=ROOT, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class _Lines:
    """A child's stdout read in a thread, so that waiting for a line cannot hang."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._t = threading.Thread(target=lambda: self.lines.extend(stream), daemon=True)
        self._t.start()

    def wait_for(self, pattern: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if re.search(pattern, line):
                    return line
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r} in {self.lines}")


def _finish(proc: subprocess.Popen, timeout_s: float) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=10)
        raise AssertionError(f"{proc.args} did not finish in {timeout_s} s: {err}") from None
    return proc.returncode, out, err


def test_plant_to_twin_over_tls_with_password_and_refusals_named(tmp_path):
    pki = make_pki(tmp_path / "certs")
    port = bz.free_loopback_port()
    endpoint = f"tls/127.0.0.1:{port}"
    (tmp_path / "users.txt").write_text("plant:good-password\n")
    tls = "transport__link__tls__"
    twin_cfg = write(shipped(
        "tls-twin.json5", listen__endpoints=[endpoint], **{
            tls + "root_ca_certificate": pki["ca"], tls + "listen_certificate": pki["twin"],
            tls + "listen_private_key": pki["twin.key"],
            "transport__auth__usrpwd__dictionary_file": str(tmp_path / "users.txt")}),
        tmp_path / "twin.json5")

    def plant_cfg(name: str, ca: str, password: str) -> str:
        config = shipped("tls-plant.json5", connect__endpoints=[endpoint],
                         **{tls + "root_ca_certificate": pki[ca],
                            "transport__auth__usrpwd__user": "plant",
                            "transport__auth__usrpwd__password": password})
        return write(config, tmp_path / name)

    good = plant_cfg("good.json5", "ca", "good-password")
    wrong_password = plant_cfg("wrong_password.json5", "ca", "not-the-password")
    wrong_ca = plant_cfg("wrong_ca.json5", "other_ca", "good-password")
    plant = ("plant", "--profile", "constant", "--duration-s", "0.3", "--speedup", "3")

    twin = _twin("run", "--zenoh-config", twin_cfg, "--estimator", "none", "--duration-s", "120",
                 "--exit-when-plant-leaves")
    try:
        out = _Lines(twin.stdout)
        ready = out.wait_for(r"twin run: ready", timeout_s=120)
        assert endpoint in ready and "7447" not in ready  # where it really listens

        refused = {
            "plain TCP": _twin(*plant, "--connect", f"tcp/127.0.0.1:{port}", "--wait-s", "4"),
            "wrong password": _twin(*plant, "--zenoh-config", wrong_password, "--wait-s", "4"),
            "wrong CA": _twin(*plant, "--zenoh-config", wrong_ca, "--wait-s", "4"),
        }
        reasons = {"plain TCP": "TLS listener", "wrong password": "authentication refused",
                   "wrong CA": "unknown CA"}
        for what, proc in refused.items():
            rc, _out, err = _finish(proc, 90)
            lines = err.strip().splitlines()
            assert rc == 2, (what, err)
            assert "no twin subscribed" in lines[-1] and reasons[what] in lines[-1], (what, err)

        rc, plant_out, err = _finish(_twin(*plant, "--zenoh-config", good, "--wait-s", "30"), 90)
        assert rc == 0, err
        sent = int(re.search(r"sent (\d+) messages", plant_out).group(1))
        rc, _out, twin_err = _finish(twin, 60)  # it leaves with the plant
    finally:
        if twin.poll() is None:
            twin.kill()
            twin.communicate(timeout=10)
    assert rc == 0, twin_err
    stopped = out.wait_for(r"twin run: stopped", timeout_s=5)
    assert f"{sent} messages accepted, 0 rejected" in stopped
    # the twin's own words for each refusal
    assert "spoke plain TCP to a TLS listener" in twin_err, twin_err
    assert "does not trust our certificate (unknown CA)" in twin_err, twin_err
    assert "authentication refused" in twin_err, twin_err


def test_the_acl_example_admits_the_assets_plant_only(tmp_path):
    """acl-twin.json5 as shipped (only its port and file path moved): user ``plant`` feeds
    gearbox/demo; the same user on another asset, and another user, are never matched."""
    port = bz.free_loopback_port()
    endpoint = bz.loopback_endpoint(port)
    twin_cfg = write(shipped("acl-twin.json5", listen__endpoints=[endpoint],
                             transport__auth__usrpwd__dictionary_file=str(
                                 DOCS / "credentials.txt")), tmp_path / "twin.json5")
    plant_cfg = write(shipped("usrpwd-plant.json5", connect__endpoints=[endpoint]),
                      tmp_path / "plant.json5")
    other_user = write(shipped("usrpwd-plant.json5", connect__endpoints=[endpoint],
                               transport__auth__usrpwd__user="twin",
                               transport__auth__usrpwd__password="change-me-twin"),
                       tmp_path / "other_user.json5")
    plant = ("plant", "--duration-s", "0.3", "--speedup", "3")
    twin = _twin("run", "--zenoh-config", twin_cfg, "--estimator", "none", "--duration-s",
                 "120", "--exit-when-plant-leaves")
    try:
        out = _Lines(twin.stdout)
        out.wait_for(r"twin run: ready", timeout_s=120)
        denied = [_twin(*plant, "--zenoh-config", plant_cfg, "--prefix", "gearbox/other",
                        "--wait-s", "3"),
                  _twin(*plant, "--zenoh-config", other_user, "--wait-s", "3")]
        for proc in denied:
            rc, _out, err = _finish(proc, 90)
            assert rc == 2 and "access_control" in err.strip().splitlines()[-1], err
        rc, plant_out, err = _finish(_twin(*plant, "--zenoh-config", plant_cfg, "--wait-s",
                                           "30"), 90)
        assert rc == 0, err
        sent = int(re.search(r"sent (\d+) messages", plant_out).group(1))
        rc, _out, twin_err = _finish(twin, 60)
    finally:
        if twin.poll() is None:
            twin.kill()
            twin.communicate(timeout=10)
    assert rc == 0, twin_err
    assert f"{sent} messages accepted, 0 rejected" in out.wait_for(r"stopped", timeout_s=5)
