"""Benchmark: how many assets one machine carries, live, before a twin falls behind.

For each speed (1000 and 3500 rpm) and tracker (open loop, UKF), runs N twins (``twin run``,
one process each, as ``twin fleet`` starts them) behind one Zenoh router on loopback, and N
plants publishing the shipped recording of that speed in real time (``twin plant --drive``:
cheap, so the plants' own CPU is not counted against the twins). N grows from 1 until a
twin reports ``behind``, loses or sheds data, or lags by more than ``--max-lag-s``; the
capacity is the last N that passed. The yardstick of bench/yardstick.py is printed beside it:
scale the capacity by the ratio of two machines' yardsticks to compare them.

Usage: python bench/bench_fleet.py [--max-assets 8] [--max-lag-s 1.0] [--only 1000:none,...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from yardstick import yardstick_line  # noqa: E402

from bridges import zenoh_io as bz  # noqa: E402
from twin.cli.status import collect  # noqa: E402

RECORDINGS = {1000: ROOT / "recordings" / "constant_1000rpm_10um.mcap",
              3500: ROOT / "recordings" / "constant_3500rpm_20um.mcap"}
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _twin(*args: str, log: Path) -> subprocess.Popen:
    f = open(log, "wb")  # noqa: SIM115 - the child owns it
    try:
        return subprocess.Popen([sys.executable, "-m", "twin.cli", *args], env=ENV,
                                stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    finally:
        f.close()


def trial(n: int, rpm: int, estimator: str, max_lag_s: float, work: Path) -> dict:
    """N twins and N plants for one recording's length; what the twins reported."""
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    names = [f"bench-{i}" for i in range(n)]
    twins, plants = [], []
    worst = {"max_lag_s": 0.0, "behind": False, "shed": 0, "lost": 0, "rejected": 0,
             "states": set()}
    with bz.run_router(endpoint), bz.open_session(
            bz.make_config(connect=endpoint, mode="client")) as session:
        try:
            for a in names:
                twins.append(_twin("run", "--prefix", f"gearbox/{a}", "--connect", endpoint,
                                   "--mode", "client", "--estimator", estimator,
                                   "--no-status-line", "--exit-when-plant-leaves",
                                   log=work / f"{a}-twin.log"))
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:  # every twin ready (compiled, subscribed)
                rows = collect(session, timeout_s=1.0)
                if all(rows.get(a) and rows[a].twin_alive for a in names):
                    break
                time.sleep(0.5)
            for a in names:
                plants.append(_twin("plant", "--prefix", f"gearbox/{a}", "--connect",
                                    endpoint, "--mode", "client", "--drive",
                                    str(RECORDINGS[rpm]), "--wait-s", "60",
                                    log=work / f"{a}-plant.log"))
            while any(p.poll() is None for p in plants):
                for r in collect(session, timeout_s=1.0).values():
                    if r.lag_s is not None:
                        worst["max_lag_s"] = max(worst["max_lag_s"], r.lag_s)
                    worst["states"].add(r.state)
                    worst["behind"] |= r.state == "behind"
                    worst["shed"] = max(worst["shed"], r.shed or 0)
                    worst["lost"] = max(worst["lost"], r.lost or 0)
                    worst["rejected"] = max(worst["rejected"], r.rejected or 0)
                time.sleep(0.5)
        finally:
            for p in plants + twins:
                if p.poll() is None:
                    p.terminate()
            for p in plants + twins:
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    p.kill()
    worst["states"] = sorted(s for s in worst["states"] if s)
    worst["carried"] = (not worst["behind"] and worst["max_lag_s"] <= max_lag_s
                        and worst["shed"] == 0 and worst["lost"] == 0)
    return worst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-assets", type=int, default=8)
    ap.add_argument("--max-lag-s", type=float, default=1.0,
                    help="a twin lagging more than this is not keeping up (default 1 s)")
    ap.add_argument("--only", default="1000:none,1000:ukf,3500:none,3500:ukf",
                    help="speed:estimator pairs to measure")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args()
    print(yardstick_line(), flush=True)
    print(f"machine: {os.cpu_count()} CPUs; plants replay recordings (cheap); a twin is "
          f"carried while it is never behind, loses or sheds nothing and lags <= "
          f"{args.max_lag_s:g} s", flush=True)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for pair in args.only.split(","):
            rpm_s, estimator = pair.split(":")
            rpm = int(rpm_s)
            capacity = 0
            for n in range(1, args.max_assets + 1):
                t0 = time.monotonic()
                r = trial(n, rpm, estimator, args.max_lag_s, Path(tmp))
                print(f"  {rpm} rpm {estimator:>4}: {n} assets -> "
                      f"{'carried' if r['carried'] else 'NOT carried'} (max lag "
                      f"{r['max_lag_s']:.2f} s, states {r['states']}, shed {r['shed']}, "
                      f"lost {r['lost']}; {time.monotonic() - t0:.0f} s)", flush=True)
                if not r["carried"]:
                    break
                capacity = n
            results.append({"speed_rpm": rpm, "estimator": estimator, "assets": capacity})
            print(f"{rpm} rpm, {'UKF' if estimator == 'ukf' else 'open loop'}: "
                  f"{capacity} assets on this machine", flush=True)
    print(yardstick_line(), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
