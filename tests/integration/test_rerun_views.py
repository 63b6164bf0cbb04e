"""Every panel of each command's Rerun blueprint has data in the .rrd that command writes, and
the files come out compacted (``rerun rrd stats`` does not call them unoptimized)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bridges import rerun_log as br
from twin.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[2]
RECORDING = ROOT / "recordings" / "constant_1000rpm_10um.mcap"
RERUN = br._rerun_cli()
needs_cli = pytest.mark.skipif(RERUN is None, reason="rerun CLI not installed")


def _entities_with_data(path: Path) -> set[str]:
    from rerun.chunk import RrdReader

    out = set()
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.num_rows and chunk.entity_path != "/__properties":
            out.add(chunk.entity_path)
    return out


def _file_blueprints(path: Path) -> list[set[tuple[str, str]]]:
    """(view class, origin) of the views of every blueprint stored in the file."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    out = []
    for store in reader.blueprints():
        views = set()
        for chunk in reader.stream(store=store).to_chunks():
            batch = chunk.to_record_batch()
            names = batch.schema.names
            if "ViewBlueprint:space_origin" in names and "ViewBlueprint:class_identifier" in names:
                for cls, origin in zip(batch.column("ViewBlueprint:class_identifier").to_pylist(),
                                       batch.column("ViewBlueprint:space_origin").to_pylist(),
                                       strict=True):
                    if cls and origin:
                        views.add((cls[0], origin[0]))
        out.append(views)
    return out


_CLASS = {"TimeSeriesView": "TimeSeries", "BarChartView": "BarChart",
          "Spatial2DView": "2D"}


def assert_every_view_has_data(path: Path, blueprint) -> None:
    entities = _entities_with_data(path)
    views = br.blueprint_views(blueprint)
    assert views
    empty = [(name, origin) for _kind, origin, name in views
             if not any(e == origin or e.startswith(origin + "/") for e in entities)]
    assert not empty, f"views without data in {path.name}: {empty}"
    # the blueprint in the file is this one
    wanted = {(_CLASS[k], o) for k, o, _n in views}
    assert wanted in _file_blueprints(path), "the command's blueprint is not in the file"


def rrd_stats(path: Path) -> tuple[int, int, str]:
    """(lower bound, effective chunk count, full text) from ``rerun rrd stats``."""
    out = subprocess.run([RERUN, "rrd", "stats", str(path)], capture_output=True, text=True,
                         timeout=120)
    text = out.stdout + out.stderr
    bound = re.search(r"theoretical lower bound:\s*([\d\s]+?) chunks", text)
    eff = re.search(r"effective:\s*([\d\s]+?) chunks", text)
    assert out.returncode == 0 and bound and eff, text
    return int(bound.group(1).replace(" ", "")), int(eff.group(1).replace(" ", "")), text


def assert_compact(path: Path) -> None:
    bound, effective, text = rrd_stats(path)
    assert "unoptimized" not in text
    assert effective <= 1.25 * bound + 2, (bound, effective)


@needs_cli
def test_simulate_rrd_fills_its_own_blueprint(tmp_path, capsys):
    rrd = tmp_path / "sim.rrd"
    assert cli_main(["simulate", "--duration-s", "0.3", "--settle-s", "0.05",
                     "--rrd", str(rrd)]) == 0
    capsys.readouterr()
    assert_every_view_has_data(rrd, br.simulate_blueprint())
    assert_compact(rrd)


@needs_cli
def test_record_rrd_fills_its_own_blueprint(tmp_path, capsys):
    rrd = tmp_path / "rec.rrd"
    assert cli_main(["record", "--profile", "constant", "--speed-rpm", "1000",
                     "--duration-s", "0.3", "--settle-s", "0.05", "--out",
                     str(tmp_path / "rec.mcap"), "--rrd", str(rrd)]) == 0
    capsys.readouterr()
    assert_every_view_has_data(rrd, br.record_blueprint())
    assert_compact(rrd)


@needs_cli
def test_live_twin_rrd_fills_every_panel_and_is_compact(tmp_path, capsys):
    """What `twin demo` and `twin run` write (the same sinks, via `twin replay` here, which is
    faster): gear view and spectra included, every panel filled, chunks near the bound."""
    rrd = tmp_path / "live.rrd"
    assert cli_main(["replay", str(RECORDING), "--rrd", str(rrd)]) == 0
    capsys.readouterr()
    assert_every_view_has_data(rrd, br.live_blueprint(estimator=True))
    assert_compact(rrd)
    contents = br.read_rrd(rrd)
    frames = [b for e, b in contents.chunks if e == "/gears/pinion"]
    times = np.sort(np.concatenate([br.chunk_times_ns(b) for b in frames]))
    assert 15 <= times.size <= 21  # 5 Hz over 4 s of data
    assert np.all(np.diff(times) >= 200_000_000)
    spectra = [b for e, b in contents.chunks if e == "/spectrum/a_xp"]
    assert 6 <= sum(b.num_rows for b in spectra) <= 9  # 2 Hz, once a 0.2 s window is full


@pytest.mark.skipif(sys.platform != "linux", reason="uses the rerun CLI binary")
def test_rerun_cli_is_found():
    assert RERUN is not None and Path(RERUN).exists()


@needs_cli
def test_open_loop_twin_gets_a_blueprint_without_the_filter(tmp_path, capsys):
    rrd = tmp_path / "open_loop.rrd"
    assert cli_main(["replay", str(RECORDING), "--estimator", "none", "--rrd", str(rrd)]) == 0
    capsys.readouterr()
    blueprint = br.live_blueprint(estimator=False)
    assert "/filter" not in {o for _k, o, _n in br.blueprint_views(blueprint)}
    assert_every_view_has_data(rrd, blueprint)
