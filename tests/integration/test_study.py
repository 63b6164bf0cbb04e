"""The paper study: physics trends in the model (short runs) and the CLI's summary."""

import json
import math

import numpy as np
import pytest

from twin.cli import main
from twin.drives import Drive
from twin.meshing import mesh_state
from twin.model import build_model
from twin.params import song2025
from twin.simulation import amplitude_spectrum, simulate
from twin.study import SUMMARY_KEYS, analysis

P = song2025()
FS = 20000.0


def _run(kind, rpm, clearance, revs, params=P, settle=0.2):
    m = build_model(params, kind)
    return simulate(m, Drive.from_params(params, rpm), revs * 60.0 / rpm, settle_s=settle,
                    sample_rate_hz=FS, clearance_m=clearance)


def _line(x, f0):
    f, a = amplitude_spectrum(x, FS)
    return analysis.line_amplitude(f, a, f0)


@pytest.fixture(scope="module")
def clearance_runs():
    return {c: _run("dynamic", 3500, c, 20) for c in (10e-6, 20e-6, 30e-6)}


@pytest.fixture(scope="module")
def runs_1000():
    return {k: _run(k, 1000, 10e-6, 10) for k in ("dynamic", "classic")}


def test_means_grow_with_bearing_clearance(clearance_runs):
    c = sorted(clearance_runs)
    mean = {q: [float(np.mean(clearance_runs[x][q])) for x in c]
            for q in ("center_distance_m", "pressure_angle_rad", "half_backlash_m",
                      "contact_ratio")}
    for q in ("center_distance_m", "pressure_angle_rad", "half_backlash_m"):
        assert np.all(np.diff(mean[q]) > 0), q
    assert np.all(np.diff(mean["contact_ratio"]) < 0)
    # the ring moves at most by the extra clearance, and L by less than that
    dl = np.diff(mean["center_distance_m"])
    assert np.all(dl < np.diff(c))
    # the means move together as Eq. 3 and Eq. 27 say: dalpha = dL/(L tan a), db = sin(a) dL
    g = P.gears
    lm = mean["center_distance_m"][1]
    alpha = math.acos(g.base_radius_sum_m / lm)
    da = mean["pressure_angle_rad"][2] - mean["pressure_angle_rad"][0]
    db = mean["half_backlash_m"][2] - mean["half_backlash_m"][0]
    dl_tot = mean["center_distance_m"][2] - mean["center_distance_m"][0]
    assert da == pytest.approx(dl_tot / (lm * math.tan(alpha)), rel=0.1)
    assert db == pytest.approx(math.sin(alpha) * dl_tot, rel=0.1)


def test_clearance_widens_x_p_but_not_its_rotation_line(clearance_runs):
    # The paper (Fig. 14b) says the rotation-frequency line grows with the clearance. In the
    # model it does not: under the ~3.2 kN mesh load the loaded balls' deflection beyond the
    # clearance (and so the tangent stiffness the torque fluctuation sees) is set by the load,
    # and the clearance only offsets the ring. The overall swing of x_p still grows.
    f_rot = 3500 / 60.0
    c = sorted(clearance_runs)
    amps = [_line(clearance_runs[x]["x_p_m"], f_rot) for x in c]
    assert abs(amps[-1] / amps[0] - 1.0) < 0.03
    ptp = [np.ptp(clearance_runs[x]["x_p_m"]) for x in c]
    assert ptp[0] < ptp[1] < ptp[2]
    assert ptp[2] > 1.1 * ptp[0]


def test_static_tvms_falls_as_centre_distance_grows():
    m = build_model(P)
    l0 = P.gears.center_distance0_m
    mean, ptp, two = [], [], []
    for dl in (-0.4e-3, 0.0, 0.4e-3, 0.8e-3):
        k, curve, npairs = analysis.static_tvms(m, l0 + dl)
        mean.append(k)
        ptp.append(np.ptp(curve))
        two.append(np.mean(npairs >= 2))
        # the double-contact share of a mesh cycle is eps - 1 (Eq. 11)
        eps = mesh_state(P.gears, center_distance_m=l0 + dl).contact_ratio
        assert two[-1] == pytest.approx(eps - 1.0, abs=2e-3)
    assert np.all(np.diff(mean) < 0)
    assert np.all(np.diff(ptp) < 0)


def test_dynamic_tvms_has_rotation_sidebands_classic_lacks(runs_1000):
    f_rot, f_mesh = 1000 / 60.0, 20 * 1000 / 60.0
    out = {}
    for kind, r in runs_1000.items():
        k = r["mesh_stiffness_N_per_m"]
        main_line = _line(k, f_mesh)
        side = max(_line(k, f_mesh - f_rot), _line(k, f_mesh + f_rot))
        out[kind] = side / main_line
    # the centre moves at the rotation frequency (Eq. 31-32 torques), which modulates the
    # contact phase and the path of contact; the classic TVMS follows the nominal angle only
    assert out["dynamic"] > 1e-4
    assert out["classic"] < 0.01 * out["dynamic"]


def test_speed_leaves_centres_but_widens_fluctuations(runs_1000, clearance_runs):
    slow, fast = runs_1000["dynamic"], clearance_runs[10e-6]
    # the mean load (torque means) is the same at both speeds: the centre stays within 3 um
    assert abs(np.mean(fast["center_distance_m"]) - np.mean(slow["center_distance_m"])) < 3e-6
    for q in ("center_distance_m", "pressure_angle_rad", "half_backlash_m", "dte_m"):
        assert np.ptp(fast[q]) > np.ptp(slow[q]), q


def test_paper_consistency_against_closed_forms():
    g = P.gears
    c = analysis.paper_consistency(g)
    ra, rb = g.addendum_radius_m("pinion"), g.base_radius_m("pinion")
    for rpm, pap in analysis.PAPER_CENTRES.items():
        l = pap["center_distance_m"]
        aw = math.acos(2 * rb / l)
        # textbook contact ratio of a 20/20 pair at centre distance l
        eps = (2 * math.sqrt(ra**2 - rb**2) - l * math.sin(aw)) / (
            math.pi * g.module_m * math.cos(g.pressure_angle0_rad))
        im = c["implied_by_center_distance"][str(rpm)]
        assert im["contact_ratio"] == pytest.approx(eps, rel=1e-9)
        assert im["pressure_angle_rad"] == pytest.approx(aw, rel=1e-12)
        b = g.half_backlash0_m + 2 * rb * ((math.tan(aw) - aw)
                                           - (math.tan(g.pressure_angle0_rad)
                                              - g.pressure_angle0_rad))
        assert im["half_backlash_m"] == pytest.approx(b, rel=1e-9)
    # the paper's contact ratio rises with speed while its centre distance grows: impossible
    sc = c["speed_change"]
    assert sc["center_distance_m"]["paper"] > 0
    assert sc["contact_ratio"]["paper"] > 0
    assert sc["contact_ratio"]["implied_by_center_distance_change"] < 0


def test_calibrated_hertz_constant_reproduces_paper_centre_distance():
    runner = analysis.Runner()
    target = analysis.PAPER_CENTRES[1000]["center_distance_m"]
    kb = analysis.calibrate_hertz(runner, target)
    assert kb is not None and kb > P.bearing.hertz_constant_N_per_m1p5
    # a dynamic run (not the static solve used by the root finder) lands near the target
    p = P.replace(**{"bearing.hertz_constant_N_per_m1p5": kb})
    r = _run("dynamic", 1000, 10e-6, 6, params=p)
    assert float(np.mean(r["center_distance_m"])) == pytest.approx(target, abs=5e-6)


def test_summary_json_has_documented_keys(tmp_path, capsys):
    out = tmp_path / "study"
    rc = main(["study", "paper", "--out", str(out), "--only", "fig06,consistency", "--json",
               "--no-progress"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    on_disk = json.loads((out / "summary.json").read_text())
    assert printed.keys() == on_disk.keys()
    expected = {k for k, (by, _) in SUMMARY_KEYS.items() if by in ("always", "fig06")}
    assert set(on_disk) == expected
    report = (out / "REPORT.md").read_text()
    for key in SUMMARY_KEYS:
        assert f"`{key}`" in report
    for name in on_disk["figures"].values():
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in report
    ecc = on_disk["eccentric"]
    # kinematic 0.5 mm orbit: L spans L0 -/+ e, smallest at t = 0
    assert ecc["center_distance_at_t0_m"] == pytest.approx(0.2 - 0.5e-3, abs=1e-9)
    assert ecc["center_distance_max_m"] == pytest.approx(0.2 + 0.5e-3, abs=1e-8)
    assert ecc["half_backlash_min_m"] < 0.0


def test_unknown_figure_id_is_a_user_error(tmp_path):
    assert main(["study", "paper", "--out", str(tmp_path), "--only", "fig99"]) == 2
