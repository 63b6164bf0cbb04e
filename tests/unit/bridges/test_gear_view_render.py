"""The gear view's labels do not overlap when the view is drawn.

The Rerun viewer itself needs a GPU or a browser; the scene is drawn here from the .rrd with
matplotlib instead, each label at its point as the viewer places it, at the size of a
typical panel (800 x 500 px). A line strip's own label would sit at the middle of the strip
(the gear's centre for a closed outline); that is how "pinion" landed on "O_p" before.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bridges import rerun_log as br  # noqa: E402
from twin.cli.views import GearFrame, log_gear_frames  # noqa: E402
from twin.model import ACOEF, BCOEF, build_model  # noqa: E402
from twin.params import load_parameters  # noqa: E402


def _latest(contents, entity):
    chunks = [b for e, b in contents.chunks if e == entity]
    b = max(chunks, key=lambda b: br.chunk_times_ns(b).max())
    return b, int(np.argmax(br.chunk_times_ns(b)))


def _overlaps(labels: list[tuple[str, np.ndarray]], strips: list[np.ndarray]) -> list:
    fig, ax = plt.subplots(figsize=(8, 5), dpi=100)
    for s in strips:
        ax.plot(s[:, 0], s[:, 1], lw=0.8)
    texts = [ax.text(p[0], p[1], text, fontsize=12, ha="left", va="bottom")
             for text, p in labels]
    ax.set_aspect("equal")
    ax.invert_yaxis()  # Rerun's 2D views have y down
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in texts]
    plt.close(fig)
    return [(labels[i][0], labels[j][0]) for i in range(len(boxes))
            for j in range(i + 1, len(boxes)) if boxes[i].overlaps(boxes[j])]


def test_gear_view_labels_do_not_overlap(tmp_path):
    params = load_parameters("song2025")
    p = build_model(params).P
    path = tmp_path / "gears.rrd"
    q = np.array([2e-6, -3e-6, 1e-6, 2e-6, 0.0])
    with br.RerunLogger(rrd_path=path) as lg:
        log_gear_frames(lg, [GearFrame(0, q, 0.3, 0.36, 1e-4)], params, p[ACOEF], p[BCOEF])
    contents = br.read_rrd(path)
    strips = []
    for entity in ("/gears/pinion", "/gears/gear", "/gears/line_of_action"):
        b, r = _latest(contents, entity)
        strips.append(np.array(b.column("LineStrips2D:strips")[r].as_py()[0]))
        if entity != "/gears/line_of_action":  # the outlines carry no label of their own
            assert ("LineStrips2D:labels" not in b.schema.names
                    or b.column("LineStrips2D:labels")[r].as_py() is None)
    labels = []
    for entity in ("/gears/centers", "/gears/names"):
        b, r = _latest(contents, entity)
        pos = np.array(b.column("Points2D:positions")[r].as_py())
        labels += list(zip(b.column("Points2D:labels")[r].as_py(), pos, strict=True))
    assert [t for t, _ in labels] == ["O_p", "O_g", "pinion", "gear"]
    assert _overlaps(labels, strips) == []
    # where a strip's own label would have gone (its middle), "pinion" covers "O_p"
    as_before = [labels[0], labels[1], ("pinion", strips[0].mean(axis=0)),
                 ("gear", strips[1].mean(axis=0))]
    assert ("O_p", "pinion") in _overlaps(as_before, strips)
