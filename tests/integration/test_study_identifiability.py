"""``twin study identifiability --quick``: the Fisher information is a Fisher information,
the bounds scale with the noise, the sensitivities do not depend on the step, the clearance
and K_b are confounded at constant load and separated by a load step; the files and keys
that ``twin calibrate`` reads are there."""

from __future__ import annotations

import json

import numpy as np
import pytest

from twin.cli import main
from twin.params import song2025
from twin.study.identifiability import (
    CONDITIONS,
    PARAMETERS,
    _accelerations,
    _drive,
    _perturbed,
    analyse_fim,
    run_condition,
    window_of,
)
from twin.study.identifiability_report import QUICK
from twin.study.identifiability_summary import I_C, I_K, NAMES

BY_NAME = {c.name: c for c in CONDITIONS}


@pytest.fixture(scope="module")
def steady():
    return run_condition(song2025(), BY_NAME["3500_steady"], QUICK)


@pytest.fixture(scope="module")
def loadstep():
    return run_condition(song2025(), BY_NAME["3500_loadstep"], QUICK)


def test_fim_is_symmetric_positive_semidefinite(steady):
    fim = steady.fim(QUICK.noise_rms_m_per_s2)
    np.testing.assert_array_equal(fim, fim.T)
    w = np.linalg.eigvalsh(fim)
    assert w.min() >= -1e-9 * w.max()


def test_bounds_scale_as_the_noise(steady):
    a1 = analyse_fim(steady.fim(0.1))
    a2 = analyse_fim(steady.fim(0.3))
    np.testing.assert_allclose(a2["crb_all"], 3.0 * a1["crb_all"], rtol=1e-6)
    np.testing.assert_allclose(a2["crb_alone"], 3.0 * a1["crb_alone"], rtol=1e-9)


def test_sensitivities_do_not_depend_on_the_step(steady):
    dis = steady.step_disagreement
    assert dis[I_C] < 0.01 and dis[I_K] < 0.01
    assert np.all(dis[:9] < 0.05)  # 3500 rpm, steady torque: a smooth response


def test_the_jacobian_predicts_a_combined_perturbation(steady):
    """Linearity: a(theta + d) - a(theta) = J d + O(d^2) for a joint change of clearance and
    K_b: small against the change, and halving d halves the relative error."""
    params = song2025()
    cond = BY_NAME["3500_steady"]
    window = window_of(cond, QUICK)
    drive = _drive(params, cond, window, QUICK.settle_s)

    def relative_error(scale: float) -> float:
        d = np.zeros(len(PARAMETERS))
        d[I_C], d[I_K] = 0.002 * scale, -0.0015 * scale
        changed = _perturbed(_perturbed(params, PARAMETERS[I_C], d[I_C]), PARAMETERS[I_K],
                             d[I_K])
        actual = (_accelerations(changed, drive, window, QUICK) - steady.acc).ravel()
        return float(np.linalg.norm(actual - steady.jacobian @ d) / np.linalg.norm(actual))

    big, small = relative_error(1.0), relative_error(0.5)
    assert big < 0.02
    assert 1.5 < big / small < 2.6  # second-order remainder


def test_gain_column_is_the_sensor_models_response(steady):
    from twin.sensor_chain import SensorChain
    from twin.sensors import SensorModel

    h = 1e-6
    chain = SensorChain(SensorModel(gain=(1.0, float(np.exp(h)), 1.0, 1.0)), 10000.0)
    numeric = ((chain.process(steady.acc) - steady.acc) / h).ravel()
    column = steady.jacobian[:, NAMES.index("gain_a_yp")]
    np.testing.assert_allclose(numeric, column, rtol=1e-5, atol=1e-6 * np.abs(column).max())


def test_clearance_and_hertz_constant_are_confounded_at_constant_load(steady, loadstep):
    def corr(r):
        f = r.fim(0.1)[np.ix_([I_C, I_K], [I_C, I_K])]
        cov = np.linalg.inv(f)
        return cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
    assert corr(steady) > 0.9
    assert abs(corr(loadstep)) < 0.8  # a load change moves the deflection by K_b alone


def test_quick_study_writes_report_figures_and_summary(tmp_path, capsys):
    out = tmp_path / "id"
    assert main(["study", "identifiability", "--out", str(out), "--quick"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "REPORT.md").read_text().startswith("# Identifiability")
    for png in summary["figures"].values():
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(summary["conditions"]) == {c.name for c in CONDITIONS}
    for cond in summary["conditions"].values():
        assert set(cond["crb"]) == set(NAMES) == set(cond["identifiable"])
        assert set(cond["verdict"].values()) <= {"identifiable", "identifiable_if_others_known",
                                                 "not_identifiable", "unreliable"}
    rec = summary["recommended"]
    assert rec["condition"] in summary["conditions"]
    assert "clearance" in rec["augment"] and "clearance" not in rec["calibrate"]
    assert set(rec["augment"]) | set(rec["carry_as_uncertainty"]) == set(NAMES)
    ch = summary["conditions"]["3500_steady"]["clearance_vs_hertz"]
    assert ch["correlation_pair"] > 0.9
    # the replay: about 2 um of clearance per 1 % of K_b; the linearised fit agrees
    assert 0.5 < ch["clearance_bias_um_per_pct_hertz_alone"] < 4.0
    assert "wrote REPORT.md" in capsys.readouterr().out


def test_quick_study_json_equals_the_summary_file(tmp_path, capsys):
    # the full study's 6000 rpm bounds are infinite (chaos): null in both, not a failure at
    # the very end (tests/unit/twin/test_json_values.py)
    out = tmp_path / "id"
    assert main(["study", "identifiability", "--out", str(out), "--quick", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads((out / "summary.json").read_text())
