"""Named parameter sets: each writes out its values and says where they come from.

A parameter set is the physics of one gearbox and its nominal operating point; the numerics
(:class:`twin.params.Solver`) and the filter's tuning are not part of it. Add a set by
writing a function like :func:`song2025` and listing it in ``PARAMETER_SETS``.
"""

from __future__ import annotations

import json
import math

from . import limits
from .params import BallBearing, GearPair, LinearSupport, Loads, ParameterError, SystemParams

SONG2025_CITATION = (
    "Song, J.; Hou, L.; Ma, R.; Li, Z.; Lin, R.; Chen, Y.; Chen, Y.; Saeed, N.A. Nonlinear "
    "Dynamic Modeling of a Gear-Bearing Transmission System Based on Dynamic Meshing "
    "Parameters. Machines 2025, 13, 230. https://doi.org/10.3390/machines13030230"
)
"""The source of :func:`song2025`'s printed values (Tables 1 and 2, Section 5.2)."""


def song2025() -> SystemParams:
    """The spur gear pair on ball bearings of Song et al. 2025 (Tables 1-2, Section 5.2).

    Values printed in the paper are written out here with their table; the values the paper
    leaves open are marked "open choice" and explained in the docstrings of
    :mod:`twin.params` (and README "Modelling choices").

    Returns
    -------
    SystemParams
        The set named ``song2025``; its citation is ``SONG2025_CITATION``.

    Examples
    --------
    >>> p = song2025()
    >>> p.gears.teeth_pinion, p.bearing.n_balls
    (20, 10)
    """
    alpha0 = math.radians(20.0)
    gears = GearPair(
        teeth_pinion=20,                      # Table 1
        teeth_gear=20,                        # Table 1
        module_m=10e-3,                       # Table 1
        youngs_modulus_Pa=206e9,              # Table 1
        pressure_angle0_rad=alpha0,           # Table 1
        face_width_m=30e-3,                   # Table 1
        center_distance0_m=200e-3,            # Table 1
        ste_amplitude_m=20e-6,                # Table 1, Eq. 26
        mass_pinion_kg=6.57,                  # Table 1
        mass_gear_kg=6.57,                    # Table 1
        inertia_pinion_kgm2=0.0365,           # Table 1
        inertia_gear_kgm2=0.0365,             # Table 1
        mesh_damping_ratio=0.07,              # Table 1
        half_backlash0_m=50e-6,               # Table 1
        poisson_ratio=0.3,                    # open choice: steel
        addendum_coef=1.0,                    # Appendix A
        clearance_coef=0.25,                  # Appendix A
        cutter_tip_radius_coef=0.25 / (1.0 - math.sin(alpha0)),  # open choice: full round
        bore_radius_m=23.5e-3,                # open choice: the bearing's outer ring
        mass_eccentricity_pinion_m=0.0,       # Section 5.2
        mass_eccentricity_gear_m=0.0,         # Section 5.2
        mesh_deflection_form="mid_backlash",  # open choice: see twin/model.py
    )
    bearing = BallBearing(
        inner_radius_m=10e-3,                 # Table 2
        outer_radius_m=23.5e-3,               # Table 2
        width_m=14e-3,                        # Table 2
        n_balls=10,                           # Table 2
        damping_Ns_per_m=512.64,              # Table 2
        hertz_constant_N_per_m1p5=2e8,        # Table 2
        clearance_m=10e-6,                    # Section 5.2
    )
    driven_support = LinearSupport(           # open choice (Section 3 gives none)
        stiffness_x_N_per_m=1e8,
        stiffness_y_N_per_m=1e8,
        damping_x_Ns_per_m=512.64,
        damping_y_Ns_per_m=512.64,
    )
    loads = Loads(
        speed_rpm=1000.0,                     # Section 5.2
        input_torque_mean_Nm=300.0,           # Table 1 (T_o1)
        input_torque_amplitude_Nm=100.0,      # Table 1 (T_a1), Eq. 31
        load_torque_mean_Nm=300.0,            # Table 1 (T_o2)
        load_torque_amplitude_Nm=100.0,       # Table 1 (T_a2), Eq. 32
        gravity_m_per_s2=9.81,
        gravity_direction_deg=-90.0,          # Eq. 28: -m g on the y lines
    )
    return SystemParams(name="song2025", gears=gears, bearing=bearing,
                        driven_support=driven_support, loads=loads)


PARAMETER_SETS = {"song2025": song2025}
"""The named sets ``load_parameters`` and ``--parameters`` accept."""
CITATIONS = {"song2025": SONG2025_CITATION}


def _json_depth(obj: object, stop: int) -> int:
    """Nesting depth of decoded JSON, counted without recursion up to ``stop``."""
    depth, level = 0, [obj]
    while level and depth <= stop:
        nxt: list = []
        for o in level:
            if isinstance(o, dict):
                nxt.extend(o.values())
            elif isinstance(o, list):
                nxt.extend(o)
        if nxt or any(isinstance(o, (dict, list)) for o in level):
            depth += 1
        level = nxt
    return depth


def load_parameters(name_or_path: str) -> SystemParams:
    """A named set (``song2025``) or a JSON file written by ``SystemParams.to_json``.

    Every problem with the file (missing, unreadable, too large, not JSON, nested too deeply,
    not a parameter set) is a one-line :class:`ParameterError`.
    """
    sets = PARAMETER_SETS
    if name_or_path in sets:
        return sets[name_or_path]()
    try:
        with open(name_or_path, "rb") as fh:
            raw = fh.read(limits.MAX_PARAMETER_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ParameterError(
            f"unknown parameter set {name_or_path!r}: use one of {sorted(sets)} or a JSON file"
        ) from None
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file {name_or_path!r}: "
                             f"{exc.strerror or exc}") from None
    if len(raw) > limits.MAX_PARAMETER_FILE_BYTES:
        raise ParameterError(f"parameter file {name_or_path!r} is larger than "
                             f"{limits.MAX_PARAMETER_FILE_BYTES} bytes")
    try:
        data = json.loads(raw.decode("utf-8"))
    except ValueError as exc:  # not UTF-8, not JSON, or an integer beyond Python's digit limit
        raise ParameterError(f"parameter file {name_or_path!r} is not valid JSON: "
                             f"{str(exc)[:200]}") from None
    except RecursionError:
        data = None
        depth = limits.MAX_PARAMETER_FILE_DEPTH + 1
    else:
        depth = _json_depth(data, limits.MAX_PARAMETER_FILE_DEPTH)
    if depth > limits.MAX_PARAMETER_FILE_DEPTH:
        raise ParameterError(f"parameter file {name_or_path!r} is nested deeper than "
                             f"{limits.MAX_PARAMETER_FILE_DEPTH} levels")
    return SystemParams.from_dict(data)
