"""The UKF virtual sensor against the truth of a simulated plant: convergence, honest
uncertainty (2-sigma coverage beside every error), plants that differ from the twin, noisier
sensors, faulty samples. The filter's arithmetic is tested in test_estimator_ukf.py."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from twin import estimator as estimator_module
from twin.drives import Drive
from twin.estimator import I_THETA, VirtualSensor
from twin.estimator_health import ClearanceSettling, RecoveryStreak
from twin.estimator_outputs import lognormal_moments
from twin.estimator_tuning import EstimatorTuning
from twin.model import build_model
from twin.params import song2025
from twin.plant import Plant
from twin.sensors import SensorModel
from twin.signals import ACCEL_CHANNELS, AccelBlock, TruthState
from twin.simulation import segment_table
from twin.tracking import Tracker

DT = 1e-4
SETTLE_S = 0.3
K = EstimatorTuning().update_every_samples


@pytest.fixture(scope="module")
def model():
    return build_model(song2025())


# --- against the plant -------------------------------------------------------------------------


def plant_stream(clearance_m: float, rpm: float, duration_s: float, seed: int = 2,
                 noise_m_per_s2: float = 0.1, sensor: SensorModel | None = None,
                 settle_s: float = SETTLE_S, observer=None, **changes):
    """Segments, sample times, accelerations and truth of the plant, as the loop would give;
    ``changes``: the plant's parameters that differ from the twin's (dotted names, __ for .);
    ``sensor``: the plant's accelerometer faults; ``settle_s``: the plant's run before the
    data starts; ``observer``: the plant's (``twin.plant.Plant``).
    """
    p = song2025().replace(**{"bearing.clearance_m": clearance_m},
                           **{k.replace("__", "."): v for k, v in changes.items()})
    drive = Drive.from_params(p, speed_rpm=rpm)
    plant = Plant(p, drive, seed=seed, settle_s=settle_s, sensor_model=sensor,
                  accel_noise_rms_m_per_s2=noise_m_per_s2, observer=observer)
    _, phi0 = segment_table(drive, -settle_s, int(round(settle_s / DT)), DT, 0.0)
    t_ns, acc, truth = [], [], {}
    for s in plant.samples(duration_s):
        if isinstance(s, AccelBlock):
            t_ns.append(s.times_ns())
            acc.append(s.samples)
        elif isinstance(s, TruthState):
            truth[s.t_ns] = s
    t_ns, acc = np.concatenate(t_ns), np.concatenate(acc)  # segment i ends at row i
    segs, _ = segment_table(drive, 0.0, t_ns.size, DT, phi0)
    t_in, t_load = drive.torques_Nm(np.array([0.0]), np.array([phi0]))
    return segs, t_ns, acc, truth, (float(t_in[0]), float(t_load[0]))


def feed(est, segs, t_ns, acc, block=100):
    outs = []
    for i in range(0, t_ns.size, block):
        out = est.process(segs[i:i + block], t_ns[i:i + block], acc[i:i + block])
        outs.append((out, list(est.cycle_estimates)))
    return outs


CONVERGE_S = 1.2
FAULT_S = 0.5
TRUE_C = 20e-6


@pytest.fixture(scope="module")
def converged(model):
    segs, t_ns, acc, truth, torques = plant_stream(TRUE_C, 1000.0, CONVERGE_S + FAULT_S)
    n = int(round(CONVERGE_S / DT))
    est = VirtualSensor.from_params(song2025(), *torques, model=model)
    tracker: Tracker = est  # the protocol the loop drives (not runtime-checkable)
    assert callable(tracker.process) and callable(tracker.reset)
    outs = feed(est, segs[:n], t_ns[:n], acc[:n])
    rest = (segs[n:], t_ns[n:], acc[n:])
    return est, outs, rest, truth


def test_converges_to_the_plants_clearance_and_centre_distance(converged):
    est, outs, _, truth = converged
    e = est.last_estimate
    # from the 10 um prior to the plant's 20 um, with an honest band
    assert abs(e.bearing_clearance_m - TRUE_C) < 0.5e-6
    assert abs(e.bearing_clearance_m - TRUE_C) < 2.0 * e.bearing_clearance_std_m
    assert e.bearing_clearance_std_m < 0.5e-6
    assert e.health == "ok"
    assert 0.3 < e.nis < 1.6  # the NIS ratio of a consistent filter is about 1
    assert est.counters.reference_skips == 0  # a predictable vibration: always corrected
    assert est.counters.restarts == 0  # nor ever lost
    # the dynamic centre distance against the plant's truth over the last half second
    errs, stds = [], []
    for _, ests in outs:
        for x in ests:
            if x.t_ns in truth and x.t_ns >= 0.7e9:
                errs.append(x.center_distance_m - truth[x.t_ns].center_distance_m)
                stds.append(x.center_distance_std_m)
    errs, stds = np.array(errs), np.array(stds)
    assert errs.size >= 0.45 / (K * DT)
    assert np.sqrt(np.mean(errs ** 2)) < 0.1e-6
    assert np.mean(np.abs(errs) < 2 * stds) > 0.85
    # the state stream: one state per cycle, at the cycle ends
    out, ests = outs[-1]
    assert [s.t_ns for s in out.states] == [x.t_ns for x in ests]
    assert out.estimate is ests[-1]


def cycle_ends(a: int, b: int, whole: bool = False, block: int = 100) -> list[int]:
    """Rows in [a, b) that end a cycle (with ``whole``: whose cycle lies inside [a, b)):
    ``feed`` hands over blocks of ``block`` rows, and the filter cuts each into
    round(block / K) cycles as equal as may be."""
    n_cycles = max(1, round(block / K))
    cuts = [round(block * c / n_cycles) for c in range(n_cycles + 1)]
    ends, starts = [], []
    for b0 in range(0, b, block):
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            starts.append(b0 + lo)
            ends.append(b0 + hi - 1)
    return [e for s, e in zip(starts, ends, strict=True)
            if a <= e < b and (not whole or s >= a)]


def _run_fault(converged, corrupt):
    est0, _, (segs, t_ns, acc, ), _ = converged
    est = copy.deepcopy(est0)
    acc = acc.copy()
    info = corrupt(acc)
    outs = feed(est, segs, t_ns, acc)
    health = [x.health for _, ests in outs for x in ests]
    return est, health, info, est0


def _recovered(est):
    e = est.last_estimate
    assert np.isfinite(e.bearing_clearance_m) and np.isfinite(e.center_distance_m)
    assert abs(e.bearing_clearance_m - TRUE_C) < 2e-6
    assert e.health == "ok"


def test_nan_block_and_absurd_samples_are_skipped(converged):
    def corrupt(acc):
        acc[1000:1100] = np.nan  # a whole 10 ms block lost
        # and absurd values at the ends of two later cycles
        ends = cycle_ends(1200, 1400)[:2]
        acc[ends[0], 0] = 1e7
        acc[ends[1], 2] = -np.inf
    est, health, _, est0 = _run_fault(converged, corrupt)
    # every channel of the block's cycles was dead, and one channel of two more cycles; the
    # rejections are not counted as bad updates and nothing is poisoned
    dead = est.counters.dead_channel_samples - est0.counters.dead_channel_samples
    assert dead == 4 * len(cycle_ends(1000, 1100)) + 2
    assert est.counters.rejected_updates - est0.counters.rejected_updates <= 3
    _recovered(est)


def test_channel_stuck_at_zero_is_not_used(converged):
    def corrupt(acc):
        acc[1000:2000, 1] = 0.0  # a_yp stuck for 0.1 s
    est, health, _, est0 = _run_fault(converged, corrupt)
    dead = est.counters.dead_channel_samples - est0.counters.dead_channel_samples
    assert dead == len(cycle_ends(1000, 2000, whole=True))
    _recovered(est)


def test_noise_burst_is_rejected_and_flagged(converged):
    rng = np.random.default_rng(7)

    def corrupt(acc):
        acc[1000:1500] += rng.normal(size=(500, 4)) * 10.0  # 100x the sensor noise, 50 ms
    est, health, _, est0 = _run_fault(converged, corrupt)
    rejected = est.counters.rejected_updates - est0.counters.rejected_updates
    assert rejected >= 0.6 * len(cycle_ends(1000, 1500))
    during = health[1000 // K:1500 // K]
    assert "degraded" in during or "recovering" in during
    _recovered(est)


def test_divergence_is_detected_and_recovered(converged):
    est0, _, (segs, t_ns, acc), truth = converged
    est = copy.deepcopy(est0)
    # 30 um off in y_p and sure of itself: a diverged filter, which the gate alone would keep
    # rejecting every sample
    est.ukf.x[1] += 30.0
    est.ukf.P *= 1e-10
    est.ukf.next_sigmas = None
    # Q alone would re-grow P until the gate lets the data in again after some 15 cycles;
    # a shorter patience makes the monitor step in first
    est.tuning = dataclasses.replace(est.tuning, max_rejections=5)
    outs = feed(est, segs, t_ns, acc)
    health = [x.health for _, ests in outs for x in ests]
    assert est.counters.recoveries > est0.counters.recoveries
    assert "degraded" in health[:3] and "recovering" in health[:10]
    tail = [x for _, ests in outs for x in ests if x.t_ns >= t_ns[-1] - 0.1e9]
    errs = [x.center_distance_m - truth[x.t_ns].center_distance_m for x in tail
            if x.t_ns in truth]
    assert np.sqrt(np.mean(np.square(errs))) < 1e-6


def test_a_mean_thrown_out_of_the_gearbox_is_refused(converged, monkeypatch):
    """A propagation that throws the points metres off (what the reference's correction once
    made of tooth rattle at 6000 rpm) gives no state of the gearbox: the prior is refused as a
    numerical failure, the filter restarts from its last posterior and says so, and nothing
    absurd is published."""
    est0, _, (segs, t_ns, acc), truth = converged
    est = copy.deepcopy(est0)
    bound = est.tuning.state_bound()
    real = estimator_module.propagate_points

    def astray(ys, *args):
        applied = real(ys, *args)
        if ys.shape[0] > 1:  # the filter's points, not a lone state
            ys[:, 0] += 2.0 * bound[0]
        return applied

    monkeypatch.setattr(estimator_module, "propagate_points", astray)
    failures = est.counters.numerical_failures
    out = est.process(segs[:K], t_ns[:K], acc[:K])
    assert est.counters.numerical_failures == failures + 1
    assert out.estimate.health == "recovering"
    assert np.all(np.abs(est.state) <= bound)
    e = out.estimate
    assert abs(e.center_distance_m - truth[e.t_ns].center_distance_m) < 1e-4


def test_recoveries_back_to_back_restart_from_the_prior(converged):
    """A filter that re-inflates around a wrong mean again and again starts over from its
    prior, says ``recovering`` while it converges again, and keeps its log-likelihood."""
    est0, _, (segs, t_ns, acc), _ = converged
    est = copy.deepcopy(est0)
    tu = est.tuning
    for _ in range(tu.restart_after_recoveries):
        est.counters.updates += tu.recovery_updates  # each one a recovery window after the last
        est._recover()
    ll = est.log_likelihood
    n = int(round(tu.restart_settle_s / DT)) // 2
    ests = [x for _, es in feed(est, segs[:n], t_ns[:n], acc[:n]) for x in es]
    assert est.counters.restarts == est0.counters.restarts + 1
    assert ests[0].bearing_clearance_std_m > 1e-6  # the prior's width, not the posterior's
    assert {x.health for x in ests} == {"recovering"}
    assert est.log_likelihood != ll and abs(est.log_likelihood) > abs(ll) / 2


def test_after_a_restart_health_waits_for_the_clearance_to_stop_moving():
    settle = ClearanceSettling(1.0, 40)
    settle.add(15e-6, 0.2e-6, 2.0)
    assert not settle.active  # never restarted
    settle.start()
    for k in range(150):  # climbing 0.02 um a cycle: 0.8 um a window, 4 sigma
        settle.add(15e-6 + 0.02e-6 * k, 0.2e-6, 0.01 * k)
    assert settle.active  # 1.5 s after the restart, still converging
    for k in range(40):
        settle.add(18e-6, 0.2e-6, 1.5 + 0.01 * k)
    assert not settle.active
    settle.add(30e-6, 0.2e-6, 2.0)
    assert not settle.active  # settled until the next restart


def test_recoveries_far_apart_do_not_restart():
    streak = RecoveryStreak(80)
    for update in (0, 80, 160):
        streak.add(update)
    assert streak.count == 3
    streak.add(241)
    assert streak.count == 1


def test_a_filter_whose_parameters_wandered_off_finds_the_plant_again(model):
    """A lost start seen in a replay (STE x1.25, bench_mismatch): the parameters wandered to
    where a wrong model half fits the data (mesh damping x0.21, the driven support x1.22,
    sensor axes turned 12 deg, the clearance 19 um), and recoveries, which re-inflate around
    that mean, kept it there (NIS ratio about 10 for 3 s). Put into a converged filter here,
    they keep it lost without restarts (the clearance 10-11000 um off); it must end on the
    plant."""
    segs, t_ns, acc, truth, torques = plant_stream(17e-6, 3500.0, 3.0, seed=1)
    k = 5000
    est = VirtualSensor.from_params(song2025(), *torques, model=model)
    feed(est, segs[:k], t_ns[:k], acc[:k])
    assert est.parameter_names == ["hertz_constant", "support_stiffness", "mesh_damping",
                                   "ste_amplitude", "bearing_damping", "support_damping",
                                   "sensor_turn_pinion", "sensor_turn_gear",
                                   "support_anisotropy"]
    est.ukf.x[I_THETA] = 0.631
    for name, v in (("hertz_constant", 0.048), ("support_stiffness", 0.195),
                    ("mesh_damping", -1.553), ("sensor_turn_pinion", -0.22),
                    ("sensor_turn_gear", -0.203)):
        est.ukf.x[est.parameter_index[name]] = v
    ests = [x for _, es in feed(est, segs[k:], t_ns[k:], acc[k:]) for x in es]
    assert est.counters.restarts >= 1
    s = score(ests, truth, 17e-6, 2.5)
    assert s["c_err"] < 2 * s["c_std"] + 0.1e-6
    assert s["l_rms"] < 0.1e-6
    assert "recovering" not in s["health"]


def test_reset_returns_to_the_prior(converged, model):
    est = copy.deepcopy(converged[0])
    est.reset()
    assert est.ukf.x[I_THETA] == 0.0
    assert est.clearance_m == pytest.approx(EstimatorTuning().clearance_prior_m)
    np.testing.assert_array_equal(est.ukf.P[:10, :10], est.initial_covariance()[:10, :10])


def test_after_a_hole_in_the_data_the_filter_keeps_what_it_knew_of_the_bearing(converged):
    """``resume`` (the loop's call after a long gap or shed blocks): the coordinates start
    from the prior, the clearance keeps its posterior grown by its random walk over the hole
    (a closed form: var + walk^2 gap), and the filter tracks again within the band from the
    first cycle, where a reset to the prior starts over, micrometres off."""
    est0, _, (segs, t_ns, acc), truth = converged
    gap_s = 2.0
    post_var = est0.ukf.P[I_THETA, I_THETA]
    resumed, fresh = copy.deepcopy(est0), copy.deepcopy(est0)
    resumed.resume(gap_s)
    fresh.reset()
    tu = est0.tuning
    assert resumed.ukf.x[I_THETA] == est0.ukf.x[I_THETA]
    assert resumed.ukf.P[I_THETA, I_THETA] == pytest.approx(
        post_var + tu.clearance_walk_per_sqrt_s ** 2 * gap_s, rel=1e-12)
    np.testing.assert_array_equal(resumed.ukf.P[:I_THETA, :I_THETA],
                                  est0.initial_covariance()[:I_THETA, :I_THETA])
    assert not resumed.ukf.P[:I_THETA, I_THETA:].any()  # what tied them is stale
    np.testing.assert_array_equal(resumed.noise_var, est0.noise_var)
    n = int(round(0.4 / DT))
    runs = {name: [x for _, es in feed(e, segs[:n], t_ns[:n], acc[:n]) for x in es]
            for name, e in (("resumed", resumed), ("fresh", fresh))}
    c = np.array([(x.bearing_clearance_m, x.bearing_clearance_std_m) for x in runs["resumed"]])
    assert np.all(np.abs(c[:, 0] - TRUE_C) <= 2 * c[:, 1])  # covered at every cycle
    grown_std = TRUE_C * math.sqrt(post_var + tu.clearance_walk_per_sqrt_s ** 2 * gap_s)
    assert np.abs(c[:, 0] - TRUE_C).max() < 0.5e-6 and c[:, 1].max() < 1.1 * grown_std
    assert c[-1, 1] < 0.5 * grown_std  # the data narrows it again
    # a reset starts again from the prior: 8 um off at a 9 um sigma, 1.5 um off after 0.1 s
    fresh = runs["fresh"][0]
    assert abs(fresh.bearing_clearance_m - TRUE_C) > 10 * np.abs(c[:, 0] - TRUE_C).max()
    assert fresh.bearing_clearance_std_m > 5 * c[0, 1]
    # honest about the coordinates it is finding again: recovering while it starts, then ok
    assert runs["resumed"][0].health == "recovering" and runs["resumed"][-1].health == "ok"
    assert resumed.counters.restarts == est0.counters.restarts


# --- a plant that is not the twin's model --------------------------------------------------------


def run_plant(model, c_true, rpm, duration_s, tuning=None, **plant):
    segs, t_ns, acc, truth, torques = plant_stream(c_true, rpm, duration_s, **plant)
    est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tuning)
    ests = [x for _, es in feed(est, segs, t_ns, acc) for x in es]
    return est, ests, truth


def score(ests, truth, c_true, t_from_s):
    """Final clearance error, and the 2-sigma coverage of clearance and centre distance."""
    late = [x for x in ests if x.t_ns >= t_from_s * 1e9]
    c = np.array([x.bearing_clearance_m for x in late])
    c_std = np.array([x.bearing_clearance_std_m for x in late])
    pairs = np.array([(x.center_distance_m - truth[x.t_ns].center_distance_m,
                       x.center_distance_std_m) for x in late if x.t_ns in truth])
    for x in ests:  # never a NaN, whatever the health
        assert np.isfinite([x.bearing_clearance_m, x.bearing_clearance_std_m, x.nis,
                            x.center_distance_m, x.center_distance_std_m]).all()
    return {"c_err": abs(c[-1] - c_true), "c_std": c_std[-1],
            "c_cov": float(np.mean(np.abs(c - c_true) <= 2 * c_std)),
            "l_rms": float(np.sqrt(np.mean(pairs[:, 0] ** 2))),
            "l_cov": float(np.mean(np.abs(pairs[:, 0]) <= 2 * pairs[:, 1])),
            "health": {x.health for x in late}}


def test_centre_distance_band_covers_the_twins_own_step_error(model):
    """At a steady 2800 rpm the twin's fine step puts its centre distance about 0.1 um off a
    plant equal to its model (the plant steps at 5 us): the published band must cover that,
    as the 2-sigma coverage against the plant's truth shows."""
    est, ests, truth = run_plant(model, 17e-6, 2800.0, 0.9)
    s = score(ests, truth, 17e-6, 0.4)
    assert s["l_rms"] < 0.2e-6
    assert s["l_cov"] >= 0.9
    assert s["c_cov"] >= 0.9


def feed_as_the_loop(est, segs, t_ns, acc, block=100):
    """``feed``, but two blocks at once whenever the filter's ``samples_wanted`` asks for
    more than one (``TwinLoop`` hands over blocks that follow each other); the estimates
    and the samples of each call."""
    ests, sizes, i = [], [], 0
    while i < t_ns.size:
        n = block * max(1, est.samples_wanted // block)
        est.process(segs[i:i + n], t_ns[i:i + n], acc[i:i + n])
        ests += est.cycle_estimates
        sizes.append(min(n, t_ns.size - i))
        i += n
    return ests, sizes


def test_a_settled_filter_above_the_threshold_updates_once_per_two_blocks(model, converged):
    """At 3500 rpm, once started, the filter asks for ``long_cycle_factor`` x 100 and updates
    once per 200 samples, with the accuracy of 100-sample cycles: the clearance within
    0.35 um and inside 2 sigma, the centre distance within 0.1 um RMS, both covered. At
    1000 rpm, below ``long_cycle_min_rpm``, it stays on 100."""
    tu = EstimatorTuning()
    assert converged[0].samples_wanted == tu.update_every_samples  # 1000 rpm
    segs, t_ns, acc, truth, torques = plant_stream(17e-6, 3500.0, 1.5)
    est = VirtualSensor.from_params(song2025(), *torques, model=model)
    ests, sizes = feed_as_the_loop(est, segs, t_ns, acc)
    start = round(tu.startup_s / DT / 100)  # the start-up's blocks, one by one
    assert set(sizes[:start]) == {100}
    long = tu.long_cycle_factor * tu.update_every_samples
    assert long == 200
    assert sizes[start + 5:].count(long) >= 0.9 * len(sizes[start + 5:])
    assert est.counters.updates == len(ests) <= start + (t_ns.size / 100 - start) / 2 + 5
    s = score(ests, truth, 17e-6, 0.8)
    assert s["c_err"] < 0.35e-6 and s["c_err"] < 2 * s["c_std"]
    assert s["l_rms"] < 0.1e-6 and s["l_cov"] >= 0.9 and s["c_cov"] >= 0.9
    late = [x.health for x in ests if x.t_ns >= 0.8e9]
    assert late.count("ok") >= 0.9 * len(late)  # (one false alarm on 100 as on 200)


@pytest.mark.timeout(120)  # the crawl it guards against took minutes
def test_tooth_rattle_neither_crawls_nor_throws_the_mean_away(model):
    """At 6000 rpm the teeth separate most of the time and the vibration is chaotic: the
    reference's fine-minus-coarse shift is no discretisation error there and is skipped
    (added to every point, cycle after cycle, it threw the mean metres off within 0.1 s and
    the stepper crawled through it). The filter stays in the gearbox, says it is not
    tracking, and publishes bands as wide as what it cannot know (``RATTLE_HOLD_S``)."""
    est, ests, truth = run_plant(model, 17e-6, 6000.0, 1.0)
    assert est.counters.reference_skips > 0
    assert np.all(np.abs(est.state) <= est.tuning.state_bound())
    l_err = np.array([(x.t_ns, abs(x.center_distance_m - truth[x.t_ns].center_distance_m))
                      for x in ests if x.t_ns in truth])
    # far from tracking, but no metres: the published centre distance stays where the mean's
    # bound lets the two centres go (1 mm each way: 2.83 mm of the undeflected distance),
    # and its error within that plus the plant's own excursion (0.46 mm). A start in rattle
    # is chaotic, so what it reaches depends on the CPU: 2.9-6.9 mm when the bound was 5 mm,
    # 0.3-1.05 mm at 1 mm on different machines
    b = est.tuning.state_bound()
    reach_m = math.hypot(b[0] + b[2], b[1] + b[3])
    a0 = song2025().gears.center_distance0_m
    assert max(abs(x.center_distance_m - a0) for x in ests) < reach_m
    excursion_m = max(abs(s.center_distance_m - a0) for s in truth.values())
    assert l_err[:, 1].max() < reach_m + excursion_m
    assert {x.health for x in ests[-5:]} <= {"degraded", "recovering"}
    # and its bands say what it does not know: the clearance and the centre distance covered
    late = [x for x in ests[len(ests) // 2:] if x.t_ns in truth]
    c_cov = np.mean([abs(x.bearing_clearance_m - 17e-6) <= 2 * x.bearing_clearance_std_m
                     for x in late])
    l_cov = np.mean([abs(x.center_distance_m - truth[x.t_ns].center_distance_m)
                     <= 2 * x.center_distance_std_m for x in late])
    assert c_cov == 1.0 and l_cov >= 0.9, (c_cov, l_cov)


def test_bearing_stiffer_than_the_catalogue_is_identified(model):
    """K_b 20 % below the twin's: issue 11 measured the clearance 45 um off (62 um for 17),
    +/-0.6 um. The augmented filter estimates K_b and the clearance apart (the torque
    fluctuation varies the bearing load) and its band covers the truth. On this drive the
    start lands on the clearance-K_b ridge and the filter restarts (holding the prior while
    it finds the plant, until 2.6 s; before the two dampings were in the state it found it
    at once, and K_b x0.7 restarted instead)."""
    c_true = 17e-6
    kb = song2025().bearing.hertz_constant_N_per_m1p5
    est, ests, truth = run_plant(model, c_true, 3500.0, 3.0,
                                 bearing__hertz_constant_N_per_m1p5=0.8 * kb)
    s = score(ests, truth, c_true, 2.7)
    print("K_b x0.8:", s)
    assert s["c_err"] < 1e-6 and s["c_cov"] >= 0.9
    assert s["l_rms"] < 0.1e-6 and s["l_cov"] >= 0.8
    kb_hat, kb_std = est.parameter_estimates()["hertz_constant"]
    assert abs(kb_hat / (0.8 * kb) - 1.0) < max(0.03, 3 * kb_std / kb_hat)
    assert ests[-1].hertz_constant_N_per_m1p5 == pytest.approx(kb_hat, rel=1e-9)


@pytest.fixture(scope="module")
def noise_cases(model):
    return {n: run_plant(model, 17e-6, 3500.0, 1.5, noise_m_per_s2=n) for n in (0.1, 1.0)}


def test_noisier_sensor_than_assumed_keeps_coverage(noise_cases):
    """The filter assumes 0.2 m/s^2; the sensor is 1.0. The noise is estimated from the
    residual no state explains (the sensor's noise and, in quadrature, the points' own step
    error), and with every sample in the update the clearance at 1.0
    stays close to what it is at 0.1."""
    model_residual = 0.07  # m/s^2, the sigma points' 100 us steps against the plant's 5 us
    s = {}
    for n, (est, ests, truth) in noise_cases.items():
        noise = est.noise_std_m_per_s2
        assert np.all(noise > 0.9 * n), noise
        assert np.all(noise < 1.1 * np.hypot(n, model_residual)), noise
        s[n] = score(ests, truth, 17e-6, 1.0)
        print(f"noise {n}:", s[n])
        assert s[n]["c_cov"] >= 0.9 and s[n]["l_cov"] >= 0.85
    assert s[1.0]["c_err"] < 0.5e-6
    assert s[1.0]["c_std"] < 3.0 * s[0.1]["c_std"]
    assert s[1.0]["l_rms"] < 0.1e-6


def test_a_wide_posterior_moves_to_symmetric_points_and_keeps_coverage(model):
    """At 1000 rpm a 0.5 m/s^2 sensor leaves the clearance's posterior wide (its own ln std
    about 0.01): the simplex, whose points lie 4 std out, then biases it by 0.4-0.6 um at a
    0.24 um sigma, 16-30 % covered with health ``ok``. The settled filter moves to Merwe's
    points there (EstimatorTuning.wide_sigma_points) and is covered again."""
    for seed in (0, 1):
        est, ests, truth = run_plant(model, 17e-6, 1000.0, 2.5, noise_m_per_s2=0.5, seed=seed)
        s = score(ests, truth, 17e-6, 1.0)
        assert est.counters.wide_point_cycles > 150
        assert s["c_cov"] >= 0.95 and s["l_cov"] >= 0.9, s
        assert s["c_err"] < 0.3e-6, s
        simplex = EstimatorTuning(wide_clearance_ln_std=0.0)
        est, ests, truth = run_plant(model, 17e-6, 1000.0, 2.5, tuning=simplex,
                                     noise_m_per_s2=0.5, seed=seed)
        assert est.counters.wide_point_cycles == 0
        assert score(ests, truth, 17e-6, 1.0)["c_cov"] < 0.6


def test_a_narrow_posterior_stays_on_the_simplex(converged):
    """The nominal case (1000 rpm, 0.1 m/s^2) is on the simplex once settled, and the
    switch has hysteresis: a posterior between the two bounds keeps the set it is on."""
    est = copy.deepcopy(converged[0])
    tu = est.tuning
    assert est.points_kind == tu.sigma_points  # settled: back on the simplex
    between = 0.5 * (tu.wide_clearance_ln_std + tu.narrow_clearance_ln_std)
    est.ukf.P[I_THETA, I_THETA] = between ** 2
    assert est._points_for_cycle() == tu.sigma_points
    est._use_points(tu.wide_sigma_points)
    assert est._points_for_cycle() == tu.wide_sigma_points
    est.ukf.P[I_THETA, I_THETA] = (0.9 * tu.narrow_clearance_ln_std) ** 2
    assert est._points_for_cycle() == tu.sigma_points
    est.ukf.P[I_THETA, I_THETA] = (1.1 * tu.wide_clearance_ln_std) ** 2
    assert est._points_for_cycle() == tu.wide_sigma_points
    est._rattle_left = 3  # in rattle the clearance published is its prior: the cheap set
    assert est._points_for_cycle() == tu.sigma_points


def test_reinflation_covers_the_clearance_and_the_parameters(converged):
    """A recovery widens every state, the clearance and the parameters too (capped at their
    priors), so that the published sigma says the estimate is no longer trusted."""
    est = copy.deepcopy(converged[0])
    before = np.diag(est.ukf.P).copy()
    c_std = est.last_estimate.bearing_clearance_std_m
    est._recover()
    after = np.diag(est.ukf.P)
    prior = est.prior_std() ** 2
    inflation = est.tuning.recovery_inflation
    np.testing.assert_allclose(after[:I_THETA], before[:I_THETA] * inflation, rtol=1e-9)
    expect = np.minimum(before[I_THETA:] * inflation, np.maximum(prior[I_THETA:],
                                                                 before[I_THETA:]))
    np.testing.assert_allclose(after[I_THETA:], expect, rtol=1e-9)
    assert np.all(after[I_THETA:] > before[I_THETA:])
    assert est.health() == "recovering"
    est._derived(np.array(est.model.constant_segment(1e-4)), 0)
    assert est.last_estimate.bearing_clearance_std_m > 3 * c_std
    assert np.isfinite(est.last_estimate.nis)


def test_a_drift_widens_the_whole_centre_distance_band(converged):
    """A drift ratio r (the slow states moved r times further than their covariance allowed)
    widens the published sigmas by sqrt(r), the centre distance's model error too: it is the
    larger part of that band (0.08 um against the points' 0.01-0.03 um), and with it left as
    it was a 4500 rpm plant with a 5 um clearance stood 0.2 um off at 0.083 um for 0.5 s."""
    est = copy.deepcopy(converged[0])
    seg = np.array(est.model.constant_segment(1e-4))
    est._derived(seg, 0)
    calm = est.last_estimate
    est._drift_ratio = 9.0
    est._derived(seg, 0)
    drifting = est.last_estimate
    assert drifting.center_distance_m == calm.center_distance_m  # the estimate unchanged
    assert drifting.center_distance_std_m == pytest.approx(3.0 * calm.center_distance_std_m,
                                                           rel=1e-9)
    assert calm.center_distance_std_m < 1.5 * est.tuning.center_distance_model_std_m


def test_a_clearance_past_the_models_bound_is_published_wide(converged):
    """Where the data cannot bound the clearance (tooth rattle) ln c drifts past the bound the
    model is given (546 um). The published sigma must then say so: the lognormal's own spread
    (here c_prior e^5 = 1.5 mm with a relative sigma of 0.5), not the 0.15 um of the model's
    clipped points."""
    est = copy.deepcopy(converged[0])
    est.ukf.x[I_THETA] = 5.0
    est.ukf.P[I_THETA, :] = est.ukf.P[:, I_THETA] = 0.0
    est.ukf.P[I_THETA, I_THETA] = 0.5 ** 2
    est._derived(np.array(est.model.constant_segment(1e-4)), 0)
    e = est.last_estimate
    c = EstimatorTuning().clearance_prior_m * math.exp(5.0)
    assert e.bearing_clearance_m == pytest.approx(c * math.exp(0.5 ** 2 / 2), rel=0.15)
    assert e.bearing_clearance_std_m > 0.3 * c


def test_a_clearance_as_wide_as_its_prior_is_published_as_the_lognormal_it_is(converged):
    """ln c ~ N(0, 1), as after a reset: the published clearance is the lognormal's mean and
    std, c_prior e^(1/2) and that times sqrt(e - 1), on either of the alternating sigma-point
    sets (their e^theta had swung from 12 +- 5 to 35 +- 107 um from one cycle to the next)."""
    est = copy.deepcopy(converged[0])
    est.reset()
    c0 = EstimatorTuning().clearance_prior_m
    seg = np.array(est.model.constant_segment(1e-4))
    for mirrored in (False, True):
        est.ukf.points_fn.base.mirrored = mirrored
        est._derived(seg, 0)
        e = est.last_estimate
        assert e.bearing_clearance_m == pytest.approx(c0 * math.exp(0.5), rel=1e-9)
        assert math.hypot(c0 * math.exp(0.5) * math.sqrt(math.e - 1.0),
                          est.tuning.clearance_model_std_m) == pytest.approx(
            e.bearing_clearance_std_m, rel=1e-9)
    rng = np.random.default_rng(0)  # and the closed form is the lognormal's
    draws = 3e-6 * np.exp(rng.normal(0.4, 0.3, 400_000))
    m, sd = lognormal_moments(3e-6, 0.4, 0.09, -10.0, 7.0)
    assert m == pytest.approx(draws.mean(), rel=3e-3) and sd == pytest.approx(draws.std(),
                                                                              rel=1e-2)


def test_the_sensors_turns_are_estimated_not_blamed_on_the_clearance(model):
    """Accelerometer pairs turned 3 and -1.5 degrees: before the turn states the clearance
    went 2.4 um off for a 2 degree turn, with health ``ok``. The filter finds the turns
    within their bands and the clearance stays; a 4 % gain, when the gain is estimated too
    (it is fixed by default) and the support's anisotropy is not, is found as well at this
    speed. With both (see ``EstimatorTuning.sensor_gain``) the start settled the gain at
    1.0375 +- 0.00003 and the twin held the clearance's prior: it must say so."""
    c_true = 17e-6
    fault = SensorModel(gain=(1.04,) * 4, misalignment_deg=(3.0, -1.5))
    both = EstimatorTuning(sensor_gain="estimate")
    est, ests, truth = run_plant(model, c_true, 3500.0, 1.5, tuning=both, sensor=fault)
    late = [x for x in ests if x.t_ns >= 1e9]
    assert all(x.health != "ok" for x in late
               if abs(x.bearing_clearance_m - c_true) > 2 * x.bearing_clearance_std_m)
    tuning = EstimatorTuning(sensor_gain="estimate", support_anisotropy="fixed")
    est, ests, truth = run_plant(model, c_true, 3500.0, 1.5, tuning=tuning, sensor=fault)
    s = score(ests, truth, c_true, 1.0)
    assert s["c_err"] < 0.5e-6 and s["c_cov"] >= 0.9 and s["l_rms"] < 0.1e-6
    p = est.parameter_estimates()
    for name, true in (("sensor_gain", 1.04), ("sensor_turn_pinion", math.radians(3.0)),
                       ("sensor_turn_gear", math.radians(-1.5))):
        value, std = p[name]
        assert abs(value - true) < max(3 * std, 0.002 * abs(true)), (name, value, std)


def test_a_hot_accelerometer_is_not_ok_when_the_gain_is_not_estimated(model):
    """Accelerometers 5 % hot with the gain fixed (the default): no state explains it. The
    filter either settles 1.5-5 um off with a 100-fold noise estimate, its NIS ratio near 1
    but its residual coloured (``ResidualWhiteness``: ``degraded``), or, since the start-up
    runs on the halved step throughout, keeps recovering and restarting (21-25 um, with a
    std of 0.4-7 um). Either way no estimate after the first second reads ``ok``, and what
    it publishes is the prior's band (``MISMATCH_WINDOW_S``), which covers the truth, not
    its own mean, which is off (without the hold: covered 0-32 % of the time)."""
    est, ests, truth = run_plant(model, 17e-6, 3500.0, 1.5,
                                 sensor=SensorModel(gain=(1.05,) * 4))
    late = [x for x in ests if x.t_ns >= 1.0e9]
    assert all(x.health != "ok" for x in late)
    own_std = est.clearance_m * math.sqrt(est.ukf.P[I_THETA, I_THETA])
    assert abs(est.clearance_m - 17e-6) > max(1e-6, 2 * own_std)  # its own mean is off
    assert est.mismatch.lost
    covered = [abs(x.bearing_clearance_m - 17e-6) <= 2 * x.bearing_clearance_std_m
               for x in late]
    assert np.mean(covered) >= 0.9
    # and the parameters as their priors: K_b's ln std 0.4 is a lognormal's relative std
    # sqrt(e^0.16 - 1), not the 0.0-0.1 % the filter's own K_b claims 4-8 % off
    last = late[-1]
    assert last.hertz_constant_std_N_per_m1p5 / last.hertz_constant_N_per_m1p5 == \
        pytest.approx(math.sqrt(math.expm1(0.4 ** 2)), rel=1e-9)
    # and it knows why: the residual's structure, or the recoveries it needed
    assert (est.whiteness.worst() > EstimatorTuning().residual_correlation_degraded
            or est.counters.recoveries > 0)


def test_a_twin_with_another_bore_finds_its_plant_white_and_ok():
    """Plant and twin both with a 33 mm bore (the nominal is 23.5 mm): the reference
    trajectory's own step error enters every point's accelerations, and at 12.5 us it left
    a residual no state explains with a lag-1 autocorrelation of 0.40, so that health read
    ``degraded`` with the exact parameters (and ``twin calibrate``'s check failed on a right
    fit; 0.43 here). At the 10 us default it is 0.12-0.16, and health ``ok``."""
    bore_m = 0.033
    p = song2025().replace(**{"gears.bore_radius_m": bore_m})
    # the plant settled for a second: its start-up transient colours the residual too
    segs, t_ns, acc, truth, torques = plant_stream(10e-6, 3500.0, 1.2, settle_s=1.0,
                                                   gears__bore_radius_m=bore_m)
    est = VirtualSensor.from_params(p, *torques, model=build_model(p))
    ests = [x for _, es in feed(est, segs, t_ns, acc) for x in es]
    s = score(ests, truth, 10e-6, 0.6)
    print("33 mm bore:", s, "whiteness", est.whiteness.worst())
    assert est.whiteness.worst() < est.tuning.residual_correlation_degraded
    late = [x for x in ests if x.t_ns >= 0.6e9]
    assert np.mean([x.health == "ok" for x in late]) >= 0.9
    assert s["c_cov"] >= 0.9 and s["l_cov"] >= 0.9


def test_short_blocks_from_a_daq_are_white_and_ok(model):
    """A feeder that sends 20-sample blocks (2 ms) cuts the filter's cycles to 20 samples:
    the residual outside the points' span (20 of 80 values) then read -0.13 to -0.20 for
    white noise, and health ``degraded`` much of the time on a plant equal to the model,
    tracked to 0.02 um, so that the twin published the prior. With the span's expectation
    taken off (``whiteness_span_correction``) it reads white and ``ok``; without, not."""
    segs, t_ns, acc, truth, torques = plant_stream(17e-6, 3500.0, 1.2)
    late = {}
    for correct in (True, False):
        tu = dataclasses.replace(EstimatorTuning(), whiteness_span_correction=correct)
        est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tu)
        ests = [x for _, es in feed(est, segs, t_ns, acc, block=20) for x in es]
        s = score(ests, truth, 17e-6, 0.6)
        late[correct] = np.mean([x.health == "ok" for x in ests if x.t_ns >= 0.6e9])
        print("20-sample blocks, correction", correct, s, "ok", late[correct],
              "whiteness", est.whiteness.value)
        if correct:
            assert s["c_err"] < 0.35e-6 and s["l_rms"] < 0.1e-6
            assert s["c_cov"] >= 0.9 and s["l_cov"] >= 0.9
            assert est.whiteness.worst() < 0.1
    assert late[True] >= 0.9 > late[False]


def test_a_biased_sensor_reads_as_an_unbiased_one(model):
    """Offsets of 0.5 to 9.81 m/s^2 per channel (a bias, or gravity on a DC-coupled sensor),
    uncalibrated: with the channels' offsets learnt (``channel_offsets_free``, to 0.01 m/s^2
    within 1.2 s) the twin tracks as on the unbiased sensor with the same noise draws; without, the
    same data read ``degraded`` throughout and the twin publishes its prior."""
    bias = (0.5, -9.81, 2.0, 1.0)
    runs = {}
    for free, sensor in ((True, None), (True, SensorModel(bias_m_per_s2=bias)),
                         (False, SensorModel(bias_m_per_s2=bias))):
        segs, t_ns, acc, truth, torques = plant_stream(17e-6, 3500.0, 1.2, sensor=sensor)
        tu = dataclasses.replace(EstimatorTuning(), channel_offsets_free=free)
        est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tu)
        ests = [x for _, es in feed(est, segs, t_ns, acc) for x in es]
        s = score(ests, truth, 17e-6, 0.6)
        s["ok"] = np.mean([x.health == "ok" for x in ests if x.t_ns >= 0.6e9])
        runs[(free, sensor is not None)] = (s, ests, est)
        print("offsets free", free, "biased", sensor is not None, s,
              "offsets seen", est.offsets.mean)
    (clean, c_ests, _), (biased, b_ests, b_est) = runs[(True, False)], runs[(True, True)]
    assert biased["c_err"] < 0.35e-6 and biased["l_rms"] < 0.1e-6 and biased["ok"] >= 0.9
    assert biased["c_cov"] >= 0.9 and biased["l_cov"] >= 0.9
    # the same draws give the same estimates after the start-up, within a tenth of their
    # sigma (the sensor chain of a non-default sensor rounds differently, which the start-up
    # amplifies to 0.015 um at most)
    diff = np.subtract([x.bearing_clearance_m for x in b_ests if x.t_ns >= 0.6e9],
                       [x.bearing_clearance_m for x in c_ests if x.t_ns >= 0.6e9])
    assert np.abs(diff).max() < 0.1 * clean["c_std"]
    np.testing.assert_allclose(b_est.offsets.mean, bias, atol=0.01)  # learnt
    last = b_est.last_estimate  # and published, with a std that says they are known
    published = [getattr(last, f"accel_offset_{ch}_m_per_s2") for ch in ACCEL_CHANNELS]
    stds = [getattr(last, f"accel_offset_{ch}_std_m_per_s2") for ch in ACCEL_CHANNELS]
    np.testing.assert_allclose(published, bias, atol=0.01)
    assert max(stds) < 0.01 and min(stds) > 0.0
    first = b_ests[0]  # before the data bound them: the prior's 10 m/s^2
    assert first.accel_offset_a_yp_std_m_per_s2 > 1.0
    blind = runs[(False, True)][0]
    assert blind["ok"] < 0.5 or blind["c_err"] > 1e-6


def test_a_start_up_misfit_is_not_learnt_as_sensor_noise():
    """Plant and twin both with an STE 1.25 times the nominal (what ``twin calibrate`` finds
    on such a gearbox): the first updates miss by far more than the sensor noise. Learnt as
    noise, that misfit drove the noise std from 0.2 to 7.5 m/s^2 within the start-up, the
    filter stopped listening, recovered three times and restarted, and after 0.5 s its
    clearance band covered the truth 87 % of the time, its centre distance's 46 % (checked
    with the cap lifted). Capped during the start-up (``startup_noise_std_cap``), it finds
    the plant within 0.5 s."""
    ea = 1.25 * song2025().gears.ste_amplitude_m
    p = song2025().replace(**{"gears.ste_amplitude_m": ea})
    segs, t_ns, acc, truth, torques = plant_stream(17e-6, 3500.0, 1.5, seed=1, settle_s=0.5,
                                                   gears__ste_amplitude_m=ea)
    est = VirtualSensor.from_params(p, *torques, model=build_model(p))
    ests = [x for _, es in feed(est, segs, t_ns, acc) for x in es]
    s = score(ests, truth, 17e-6, 0.5)
    print("STE x1.25:", s, "counters", est.counters)
    assert est.counters.restarts == 0
    assert s["c_cov"] >= 0.95 and s["l_cov"] >= 0.9 and s["c_err"] < 0.35e-6
    assert est.last_estimate.accel_noise_std_m_per_s2 < 0.5


def test_a_parameter_the_start_up_left_off_does_not_read_ok(model):
    """300 rpm, the plant's bearing 20 % stiffer than the twin's (K_b x1.2), uncalibrated:
    the filter finds K_b, but the start-up leaves the STE amplitude and the dampings off at
    posterior sigmas that let them relax over seconds, and the centre distance stays more
    than 2 sigma off while every innovation test reads ``ok`` (30 % of the time after 1 s
    with the drift test off). The slow states' martingale test sees
    the means move further than their covariance allows: ``recovering``, never ``ok`` off,
    and the published sigmas widened by the root of its ratio, so that the band covers the
    truth again. The estimates themselves are the same with it off. On the plant equal to
    the model it stays quiet."""
    kb = 1.2 * song2025().bearing.hertz_constant_N_per_m1p5
    runs = {}
    for plant_kb in (kb, None):
        changes = {} if plant_kb is None else {"bearing__hertz_constant_N_per_m1p5": plant_kb}
        segs, t_ns, acc, truth, torques = plant_stream(17e-6, 300.0, 2.5, seed=1, **changes)
        for ratio in (0.0, EstimatorTuning().slow_drift_ratio):
            tu = dataclasses.replace(EstimatorTuning(), slow_drift_ratio=ratio)
            est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tu)
            late = [x for _, es in feed(est, segs, t_ns, acc) for x in es
                    if x.t_ns >= 1e9 and x.t_ns in truth]
            off = np.array([abs(x.center_distance_m - truth[x.t_ns].center_distance_m)
                            > 2 * x.center_distance_std_m
                            or abs(x.bearing_clearance_m - 17e-6) > 2 * x.bearing_clearance_std_m
                            for x in late])
            ok = np.array([x.health == "ok" for x in late])
            runs[(plant_kb is not None, ratio > 0.0)] = (float(np.mean(off & ok)), ok.mean(),
                                                         late, 1.0 - off.mean())
            print("K_b x1.2" if plant_kb else "nominal", "drift ratio", ratio,
                  "ok while off", np.mean(off & ok), "ok", ok.mean(), "covered", 1 - off.mean())
    assert runs[(True, False)][0] > 0.15  # the failure this guards against is there
    assert runs[(True, False)][3] < 0.8
    assert runs[(True, True)][0] == 0.0
    # both estimates inside their widened 2 sigma: 0.89 here (0.48 with the drift test off),
    # 0.98 over bench_mismatch's 4 s
    assert runs[(True, True)][3] >= 0.85
    for field in ("bearing_clearance_m", "center_distance_m"):  # the estimates: the filter's
        np.testing.assert_array_equal([getattr(x, field) for x in runs[(True, True)][2]],
                                      [getattr(x, field) for x in runs[(True, False)][2]])
    assert runs[(False, True)][1] >= 0.95 and runs[(False, True)][0] == 0.0
    np.testing.assert_array_equal(  # quiet: not one sigma widened on the nominal plant
        [x.center_distance_std_m for x in runs[(False, True)][2]],
        [x.center_distance_std_m for x in runs[(False, False)][2]])


def test_a_restart_starts_where_the_last_start_did_not_lead(model):
    """800 rpm, the plant's driven support 20 % softer than the twin's, uncalibrated: from
    the prior mean the filter goes stiffer with the support damping sigmas off, recovers
    and restarts; restarting from the same start failed the same way for all of 4 s. The
    restarts start the identifiable stiffnesses elsewhere in their prior
    (``restart_starts``): the first, 0.5 sigma softer, locks on, and after the mismatch
    hold the twin publishes the clearance within 0.35 um, ``ok``."""
    f = 0.8
    sup = song2025().driven_support
    segs, t_ns, acc, truth, torques = plant_stream(
        17e-6, 800.0, 4.6, seed=1, driven_support__stiffness_x_N_per_m=f * sup.stiffness_x_N_per_m,
        driven_support__stiffness_y_N_per_m=f * sup.stiffness_y_N_per_m)
    res = {}
    for starts, n in (((), 30000), (EstimatorTuning().restart_starts, t_ns.size)):
        tu = dataclasses.replace(EstimatorTuning(), restart_starts=starts)
        est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tu)
        ests = [x for _, es in feed(est, segs[:n], t_ns[:n], acc[:n]) for x in es]
        late = [x for x in ests if x.t_ns >= t_ns[n - 1] - 0.4e9 and x.t_ns in truth]
        l_err = max(abs(x.center_distance_m - truth[x.t_ns].center_distance_m) for x in late)
        res[bool(starts)] = (est.counters.restarts, late, l_err)
        print("restart starts", bool(starts), "restarts", est.counters.restarts,
              "clearance", ests[-1].bearing_clearance_m, "+/-", ests[-1].bearing_clearance_std_m,
              ests[-1].health, "centre distance error over the last 0.4 s", l_err)
    assert res[False][0] >= 1 and res[False][2] > 1e-6  # the failure this guards against
    assert all(x.bearing_clearance_std_m > 5e-6 for x in res[False][1])
    restarts, late, l_err = res[True]
    assert restarts >= 1 and l_err < 0.2e-6
    assert all(abs(x.bearing_clearance_m - 17e-6) < 0.35e-6 for x in late)
    assert all(x.bearing_clearance_std_m < 0.3e-6 and x.health == "ok" for x in late)


def test_a_support_stiffer_along_one_axis_is_found(model):
    """3500 rpm, the driven support's k_x alone 0.6 times the twin's (k_y nominal),
    uncalibrated: with one common factor for k_x and k_y the model cannot represent it, the
    misfit went into the noise estimate and the twin held the clearance's prior. The
    support's anisotropy k_x / k_y in the state finds it: the clearance within 0.35 um and
    ``ok``, the ratio k_x / k_y within 3 of its sigmas of 0.6."""
    sup = song2025().driven_support
    segs, t_ns, acc, truth, torques = plant_stream(
        17e-6, 3500.0, 1.2, seed=1,
        driven_support__stiffness_x_N_per_m=0.6 * sup.stiffness_x_N_per_m)
    res = {}
    for role in ("fixed", "estimate"):
        tu = dataclasses.replace(EstimatorTuning(), support_anisotropy=role)
        est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tu)
        ests = [x for _, es in feed(est, segs, t_ns, acc) for x in es]
        late = [x for x in ests if x.t_ns >= t_ns[-1] - 0.3e9]
        res[role] = late
        print(role, ests[-1].bearing_clearance_m, "+/-", ests[-1].bearing_clearance_std_m,
              ests[-1].health, est.parameter_estimates().get("support_anisotropy"),
              "noise", est.noise_std_m_per_s2)
        if role == "estimate":
            ratio, ratio_std = est.parameter_estimates()["support_anisotropy"]
            assert abs(ratio - 0.6) < 3.0 * ratio_std + 0.01
            assert est.noise_std_m_per_s2.max() < 0.15  # the sensor's 0.1, not the misfit
    assert all(x.bearing_clearance_std_m > 5e-6 or x.health != "ok" for x in res["fixed"])
    assert all(abs(x.bearing_clearance_m - 17e-6) < 0.35e-6 and x.health == "ok"
               for x in res["estimate"])


def test_a_damping_does_not_take_up_a_stiffness_misfit(model):
    """3500 rpm, the plant's K_b 0.7 times the twin's, uncalibrated: early in the start the
    dampings took up the stiffness's misfit (the bearing's ran to +8.7 prior sigma within
    0.2 s), the filter recovered and restarted. Its parameters' means bounded at 4 prior
    sigma (``parameter_bound_sigmas``), it locks without a restart."""
    kb = 0.7 * song2025().bearing.hertz_constant_N_per_m1p5
    segs, t_ns, acc, truth, torques = plant_stream(
        17e-6, 3500.0, 2.4, seed=1, bearing__hertz_constant_N_per_m1p5=kb)
    res = {}
    for bound in (0.0, EstimatorTuning().parameter_bound_sigmas):
        tu = dataclasses.replace(EstimatorTuning(), parameter_bound_sigmas=bound)
        est = VirtualSensor.from_params(song2025(), *torques, model=model, tuning=tu)
        ests = [x for _, es in feed(est, segs, t_ns, acc) for x in es]
        i = list(est.parameter_index.values())
        res[bound] = (est.counters.restarts, ests[-1], np.max(np.abs(est.ukf.x[i])
                                                                / est.prior_std()[i]))
        print("bound", bound, "restarts", est.counters.restarts, ests[-1].bearing_clearance_m,
              ests[-1].health, "K_b", est.parameter_estimates()["hertz_constant"])
    assert res[0.0][0] >= 1  # the failure this guards against
    restarts, last, worst = res[4.0]
    assert restarts == 0 and worst <= 4.0 + 1e-12
    assert abs(last.bearing_clearance_m - 17e-6) < 0.35e-6 and last.health == "ok"


def test_restarts_try_far_starts_once_the_near_ones_failed(model):
    """The n-th restart starts the stiffnesses where ``restart_starts`` says, in turn: half a
    prior sigma either side first, then the prior mean, then 1.5 sigma either side (at
    1000 rpm with the support x1.5 the near ones failed for 12 s; the far one locked)."""
    segs, _, _, _, torques = plant_stream(17e-6, 1000.0, 0.02, seed=1)
    est = VirtualSensor.from_params(song2025(), *torques, model=model)
    sd = est.prior_std()
    starts = []
    for _ in range(2 * len(est.tuning.restart_starts)):
        est._restart(segs[0])
        starts.append(tuple(round(float(est.ukf.x[est.parameter_index[n]] / sd[
            est.parameter_index[n]]), 9) for n in ("support_stiffness", "hertz_constant")))
    near = [(-0.5, 0.0), (0.5, 0.0), (0.0, -0.5), (0.0, 0.5), (0.0, 0.0)]
    far = [(-1.5, 0.0), (1.5, 0.0), (0.0, -1.5), (0.0, 1.5)]
    assert starts == 2 * (near + far)  # and round again
    assert est.counters.restarts == 18
