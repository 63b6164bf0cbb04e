"""The packed records: one declaration each, every field used, one segment constructor."""

import numpy as np
import pytest

from twin import layout
from twin.drives import Drive
from twin.layout import (
    AUX,
    PARAMS,
    SEGMENT,
    STATE,
    make_segments,
    segments_between,
)
from twin.model import DFORM, build_model, segment_inputs
from twin.params import MESH_DEFLECTION_FORMS, song2025
from twin.simulation import segment_table


@pytest.mark.parametrize("record", [SEGMENT, PARAMS, AUX, STATE])
def test_every_declared_field_has_its_index_and_the_indices_are_its_positions(record):
    assert record.bound == set(record.names)
    assert len(set(record.names)) == record.size == len(record)
    with pytest.raises(KeyError, match="no field 'nope'"):
        record.indices("nope")


def test_the_module_constants_are_the_declared_positions():
    assert [layout.SEG_H, layout.SEG_PHI0, layout.SEG_TL1] == [0, 1, SEGMENT.size - 1]
    assert PARAMS.names[layout.RBP] == "base_radius_pinion_m"
    assert PARAMS.names[layout.IRBG] == "inv_base_radius_gear"
    assert AUX.names[layout.A_DTE] == "dte_m"


def test_every_packed_constant_is_filled_by_build_model():
    for kind in ("dynamic", "classic"):
        P = build_model(song2025(), kind).P
        assert P.shape == (PARAMS.size,)
        assert np.all(np.isfinite(P))


def test_deflection_form_code_does_not_follow_the_order_of_the_forms_tuple():
    codes = {form: build_model(song2025().replace(**{"gears.mesh_deflection_form": form})).P[DFORM]
             for form in MESH_DEFLECTION_FORMS}
    assert codes == {f: float(layout.DEFLECTION_FORM_CODES[f]) for f in MESH_DEFLECTION_FORMS}
    assert codes["mid_backlash"] == layout.FORM_MID_BACKLASH != codes["eq25_as_printed"]


def test_make_segments_broadcasts_and_segment_inputs_reads_it_back():
    phi0 = np.array([0.0, 0.1, 0.2])
    segs = make_segments(1e-4, phi0, 100.0, 110.0, 300.0, 310.0, 290.0, 280.0)
    assert segs.shape == (3, layout.NSEG) and segs.flags.c_contiguous
    phi, w, wdot, t_in, t_load = segment_inputs(0.5e-4, segs[1])
    assert w == pytest.approx(105.0) and wdot == pytest.approx(1e5)
    assert (t_in, t_load) == pytest.approx((305.0, 285.0))
    assert phi == pytest.approx(0.1 + 100.0 * 0.5e-4 + 0.5 * 1e5 * 0.5e-4**2)
    with pytest.raises(ValueError, match="1-D"):
        make_segments(np.zeros((2, 2)), 0, 0, 0, 0, 0, 0, 0)


def test_segment_table_is_the_segments_between_the_drive_samples():
    drive = Drive(speed_rpm=1000.0, to_speed_rpm=3000.0, ramp_start_s=0.0, ramp_end_s=0.01)
    segs, phi_end = segment_table(drive, 0.0, 50, 1e-4, 0.2)
    t = 1e-4 * np.arange(51)
    w, phi, t_in, t_load = drive.sample(t, 0.2)
    assert np.allclose(segs, segments_between(t, w, phi, t_in, t_load), rtol=1e-12, atol=0)
    assert phi_end == phi[-1]
    # the angles chain: each segment ends where the next starts (speed linear, angle its integral)
    ends = [segment_inputs(s[layout.SEG_H], s)[0] for s in segs[:-1]]
    assert np.allclose(ends, segs[1:, layout.SEG_PHI0], rtol=1e-12)
