"""The live twin's gear view and running spectra (twin/cli/views.py LiveViews) in a .rrd."""

from __future__ import annotations

import math

import numpy as np

from bridges import rerun_log as br
from twin import signals as sig
from twin.cli.views import LIVE_VIEW_RATE_HZ, VIEW_MAGNIFICATION, LiveViews, _outline
from twin.loop import OutputBatch
from twin.model import ACOEF, BCOEF, build_model
from twin.params import load_parameters

RATE_HZ = 10_000.0
LINE_HZ = 625.0  # exactly bin 128 of a 2048-point FFT at 10 kHz
AMPLITUDE = 3.0


def _batches(seconds: float, speed_rpm: float, angle0_rad: float):
    rng = np.random.default_rng(8)
    n_blocks = int(round(seconds / 0.01))
    for k in range(n_blocks):
        t0 = k * 10_000_000
        t = (t0 + np.arange(100) * 100_000) * 1e-9
        rows = rng.normal(scale=0.01, size=(100, 4))
        rows[:, 0] += AMPLITUDE * np.sin(2 * math.pi * LINE_HZ * t)
        w = speed_rpm * math.pi / 30.0
        speed = sig.SpeedSample(t0, speed_rpm, angle0_rad + w * t0 * 1e-9)
        states = [sig.TwinState(t0 + j * 2_000_000, center_distance_m=0.2,
                                deflection_angle_rad=2e-5, pressure_angle_rad=0.35,
                                contact_ratio=1.6, half_backlash_m=1e-4, dte_m=3e-6,
                                mesh_stiffness_N_per_m=4e8, mesh_force_N=100.0,
                                x_p_m=1e-6 * (k % 7), y_p_m=-2e-6, x_g_m=3e-6, y_g_m=0.5e-6,
                                bearing_clearance_m=1e-5)
                  for j in range(1, 6)]
        yield OutputBatch(inputs=[speed, sig.AccelBlock(t0, RATE_HZ, sig.ACCEL_CHANNELS, rows)],
                          states=states)


def test_live_views_draw_the_gears_and_find_the_line(tmp_path):
    params = load_parameters("song2025")
    p = build_model(params).P
    path = tmp_path / "views.rrd"
    with br.RerunLogger(rrd_path=path) as lg:
        views = LiveViews(lg, params, p[ACOEF], p[BCOEF])
        for batch in _batches(2.0, 1200.0, angle0_rad=0.3):
            views.write(batch)
        views.close()
    assert views.dropped == 0
    contents = br.read_rrd(path)

    # spectra twice a second once the 0.2 s window is full; the line where it was put
    spectra = [b for e, b in contents.chunks if e == "/spectrum/a_xp"]
    assert sum(b.num_rows for b in spectra) == 4  # at 0.21, 0.71, 1.21, 1.71 s
    last = max(spectra, key=lambda b: br.chunk_times_ns(b).max())
    row = int(np.argmax(br.chunk_times_ns(last)))
    amps = np.array(last.column("BarChart:values")[row].as_py()[0]["buffer"])
    freqs = np.fft.rfftfreq(2048, 1 / RATE_HZ)
    assert freqs[int(np.argmax(amps))] == LINE_HZ
    assert abs(amps.max() - AMPLITUDE) < 0.02  # Hann window, on a bin: the amplitude itself
    others = [b for e, b in contents.chunks if e == "/spectrum/a_yp"]
    assert max(np.array(b.column("BarChart:values")[0].as_py()[0]["buffer"]).max()
               for b in others) < 0.05

    # gear frames at 5 Hz of data time, centres magnified, pinion turned by the shaft angle
    frames = [b for e, b in contents.chunks if e == "/gears/pinion"]
    times = np.sort(np.concatenate([br.chunk_times_ns(b) for b in frames]))
    assert times.size == int(2.0 * LIVE_VIEW_RATE_HZ)
    np.testing.assert_array_equal(np.diff(times), 200_000_000)
    centers = [b for e, b in contents.chunks if e == "/gears/centers"]
    b = max(centers, key=lambda b: br.chunk_times_ns(b).max())
    r = int(np.argmax(br.chunk_times_ns(b)))
    t_last = int(br.chunk_times_ns(b)[r])
    k = t_last // 10_000_000
    o_p, o_g = np.array(b.column("Points2D:positions")[r].as_py())
    np.testing.assert_allclose(o_p, VIEW_MAGNIFICATION * np.array([1e-6 * (k % 7), -2e-6]),
                               rtol=1e-6)
    np.testing.assert_allclose(o_g, [params.gears.center_distance0_m + 50 * 3e-6, 50 * 0.5e-6],
                               rtol=1e-6)
    b = max(frames, key=lambda b: br.chunk_times_ns(b).max())
    r = int(np.argmax(br.chunk_times_ns(b)))
    strip = np.array(b.column("LineStrips2D:strips")[r].as_py()[0]) - o_p
    outline = _outline(params.gears, "pinion")
    if not np.array_equal(outline[0], outline[-1]):
        outline = np.vstack([outline, outline[:1]])
    w = 1200.0 * math.pi / 30.0
    rsum = params.gears.base_radius_m("pinion") + params.gears.base_radius_m("gear")
    s = 3e-6 + rsum * 2e-5  # dte + (r_bp + r_bg) * beta
    angle = 0.3 + w * t_last * 1e-9 + p[ACOEF] * s
    c, sn = math.cos(angle), math.sin(angle)
    np.testing.assert_allclose(strip, outline @ np.array([[c, -sn], [sn, c]]).T, atol=1e-6)


def test_views_work_on_their_own_thread_and_close_drains_them(tmp_path):
    import threading

    params = load_parameters("song2025")
    p = build_model(params).P
    with br.RerunLogger(rrd_path=tmp_path / "v.rrd") as lg:
        views = LiveViews(lg, params, p[ACOEF], p[BCOEF])
        seen = []
        real = views.process
        views.process = lambda b: (seen.append(threading.current_thread()), real(b))[1]
        for batch in _batches(1.0, 1000.0, 0.0):
            views.write(batch)
        views.close()
        views.close()  # idempotent
    assert views.frames == 5 and views.spectra == 2 and views.dropped == 0
    assert len(seen) == 100 and all(t is not threading.main_thread() for t in seen)
