"""Parameters of the gear-bearing system, in SI units, with validation.

The named set ``song2025`` holds Tables 1 and 2 of Song et al. 2025 exactly as printed, plus
every value the paper does not give; each of those is a named field whose docstring says why
that value was chosen (see also README "Modelling choices").
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Literal, get_args

from . import limits
from .validation import (
    ParameterError,
    check_number,
    check_operating_point,
    show_names,
    show_value,
)

_check = check_number  # the short name the groups' checks use (and estimator_tuning imports)

MeshDeflectionForm = Literal["mid_backlash", "eq25_as_printed"]
MESH_DEFLECTION_FORMS: tuple[str, ...] = get_args(MeshDeflectionForm)
GearName = Literal["pinion", "gear"]
"""Which gear of the pair: the driving ``pinion`` or the driven ``gear``."""
GEAR_NAMES: tuple[str, ...] = get_args(GearName)
ModelKind = Literal["dynamic", "classic"]
"""The paper's dynamic model (Eq. 28) or the classic one (Eq. 30)."""
MODEL_KIND_NAMES: tuple[str, ...] = get_args(ModelKind)


@dataclass(frozen=True)
class GearPair:
    """Spur gear pair (Table 1) plus the tool and blank values the paper leaves open."""

    teeth_pinion: int = 20
    """z_p, driving gear (Table 1)."""
    teeth_gear: int = 20
    """z_g, driven gear (Table 1)."""
    module_m: float = 10e-3
    """m (Table 1: 10 mm)."""
    youngs_modulus_Pa: float = 206e9
    """E (Table 1: 206 GPa)."""
    pressure_angle0_rad: float = math.radians(20.0)
    """Standard pressure angle alpha_0 (Table 1: 20 deg)."""
    face_width_m: float = 30e-3
    """B (Table 1: 30 mm)."""
    center_distance0_m: float = 200e-3
    """Standard (initial) centre distance L_0 (Table 1: 200 mm)."""
    ste_amplitude_m: float = 20e-6
    """Static transmission error amplitude e_a (Table 1: 20 um), Eq. 26."""
    mass_pinion_kg: float = 6.57
    mass_gear_kg: float = 6.57
    inertia_pinion_kgm2: float = 0.0365
    inertia_gear_kgm2: float = 0.0365
    mesh_damping_ratio: float = 0.07
    """xi_m (Table 1), Appendix B: c_m = 2 xi_m sqrt(k_m m_e)."""
    half_backlash0_m: float = 50e-6
    """Initial half backlash b_0 (Table 1: 50 um), Eq. 27."""
    # --- not in the paper -------------------------------------------------------------------
    poisson_ratio: float = 0.3
    """nu: not given by the paper; 0.3 is the usual value for steel."""
    addendum_coef: float = 1.0
    """ha*: the paper's Appendix A (ha = 1)."""
    clearance_coef: float = 0.25
    """c*: the paper's Appendix A (hc = 0.25)."""
    cutter_tip_radius_coef: float = 0.25 / (1.0 - math.sin(math.radians(20.0)))
    """rho* = rho / m of the rack cutter's tip rounding: not given; the largest full round that
    fits the rack tip, c*/(1 - sin alpha_0) = 0.380, so that the straight flank ends exactly at
    ha* m below the pitch line."""
    bore_radius_m: float = 23.5e-3
    """r_int of the gear blank used by the fillet-foundation term (Sainsot 2004): not given;
    we take the bearing outer-ring radius of Table 2 (23.5 mm), the hub the gear sits on.
    The solid-blank reading (the bore that makes a 6.57 kg blank, about 33 mm) is the other
    choice; the stiffness moves by tens of percent between them."""
    mass_eccentricity_pinion_m: float = 0.0
    """rho_p, centre of mass offset (Section 5.2: zero)."""
    mass_eccentricity_gear_m: float = 0.0
    """rho_g, centre of mass offset (Section 5.2: zero)."""
    mesh_deflection_form: MeshDeflectionForm = "mid_backlash"
    """How the dynamic model measures the mesh deflection (see twin/model.py):
    ``mid_backlash`` (default): delta = s - (r_bp + r_bg) beta - e, the rigid-involute
    deflection from the middle of the backlash, with contact where |delta| > b_t (Eq. 27);
    the mesh force then acts exactly along the contact normal on both flanks.
    ``eq25_as_printed``: Eq. 25's delta with the full projection of the centre displacement
    together with Eq. 27's b_t and Appendix B's forces; that counts the radial separation
    twice on the drive flank (separating force 2 F sin(alpha)) and not at all on the back
    flank. Kept to reproduce the paper's formulation."""

    def __post_init__(self) -> None:
        for name in ("teeth_pinion", "teeth_gear"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ParameterError(f"{name} must be an integer, got {show_value(v)}")
            if not 0 < v <= limits.MAX_TEETH:
                raise ParameterError(f"{name} = {show_value(v)} is out of range: allowed (0, "
                                     f"{limits.MAX_TEETH}]")
        _check("addendum_coef", self.addendum_coef, 0.0, 2.0, hi_open=False)
        a0 = self.pressure_angle0_rad
        _check("pressure_angle0_rad", a0, math.radians(10.0), math.radians(35.0), False, False)
        z_min = 2.0 * self.addendum_coef / math.sin(a0) ** 2
        for name in ("teeth_pinion", "teeth_gear"):
            v = getattr(self, name)
            if v < z_min:
                raise ParameterError(
                    f"{name} = {v} is out of range: the rack cuts a tooth without undercut "
                    f"only for z >= 2 ha*/sin^2(alpha_0) = {z_min:.2f}, "
                    f"allowed [{math.ceil(z_min)}, inf)"
                )
        for name in ("module_m", "youngs_modulus_Pa", "face_width_m", "center_distance0_m",
                     "mass_pinion_kg", "mass_gear_kg", "inertia_pinion_kgm2",
                     "inertia_gear_kgm2", "bore_radius_m", "addendum_coef"):
            _check(name, getattr(self, name), 0.0)
        _check("poisson_ratio", self.poisson_ratio, 0.0, 0.5)
        _check("mesh_damping_ratio", self.mesh_damping_ratio, 0.0, 1.0, lo_open=False)
        _check("half_backlash0_m", self.half_backlash0_m, 0.0, limits.MAX_BACKLASH_M,
               lo_open=False)
        _check("ste_amplitude_m", self.ste_amplitude_m, 0.0, limits.MAX_BACKLASH_M,
               lo_open=False)
        _check("clearance_coef", self.clearance_coef, 0.0, 1.0)
        rho_max = self.clearance_coef / (1.0 - math.sin(a0))
        _check("cutter_tip_radius_coef", self.cutter_tip_radius_coef, 0.0, rho_max + 1e-12,
               hi_open=False)
        for name in ("mass_eccentricity_pinion_m", "mass_eccentricity_gear_m"):
            _check(name, getattr(self, name), 0.0, limits.MAX_ECCENTRICITY_M, lo_open=False)
        if self.mesh_deflection_form not in MESH_DEFLECTION_FORMS:
            raise ParameterError(
                f"mesh_deflection_form = {show_value(self.mesh_deflection_form)} is out of range: "
                f"allowed {MESH_DEFLECTION_FORMS}"
            )
        r_f = self.root_radius_m("pinion"), self.root_radius_m("gear")
        if self.bore_radius_m >= 0.95 * min(r_f):
            raise ParameterError(
                f"bore_radius_m = {self.bore_radius_m} is out of range: allowed (0, "
                f"{0.95 * min(r_f):.6g}) (below the root circle)"
            )
        a_std = self.standard_center_distance_m
        _check("center_distance0_m", self.center_distance0_m, self.base_radius_sum_m,
               a_std + self.module_m)

    # --- derived geometry (closed form) ---------------------------------------------------
    def teeth(self, which: GearName) -> int:
        """z of the ``pinion`` or the ``gear``; any other name is an error."""
        if which == "pinion":
            return self.teeth_pinion
        if which == "gear":
            return self.teeth_gear
        raise ValueError(f"which gear: {which!r} is not one of {GEAR_NAMES}")

    def pitch_radius_m(self, which: str) -> float:
        return 0.5 * self.module_m * self.teeth(which)

    def base_radius_m(self, which: str) -> float:
        return self.pitch_radius_m(which) * math.cos(self.pressure_angle0_rad)

    def addendum_radius_m(self, which: str) -> float:
        return self.pitch_radius_m(which) + self.addendum_coef * self.module_m

    def root_radius_m(self, which: str) -> float:
        dedendum = (self.addendum_coef + self.clearance_coef) * self.module_m
        return self.pitch_radius_m(which) - dedendum

    @property
    def base_radius_sum_m(self) -> float:
        return self.base_radius_m("pinion") + self.base_radius_m("gear")

    @property
    def standard_center_distance_m(self) -> float:
        return self.pitch_radius_m("pinion") + self.pitch_radius_m("gear")

    @property
    def gear_ratio(self) -> float:
        """z_g / z_p: the driven gear turns at omega_p / gear_ratio."""
        return self.teeth_gear / self.teeth_pinion

    @property
    def equivalent_mass_kg(self) -> float:
        """m_e = J_p J_g / (J_g r_bp^2 + J_p r_bg^2), Appendix B."""
        jp, jg = self.inertia_pinion_kgm2, self.inertia_gear_kgm2
        rp, rg = self.base_radius_m("pinion"), self.base_radius_m("gear")
        return jp * jg / (jg * rp**2 + jp * rg**2)


@dataclass(frozen=True)
class BallBearing:
    """The driving gear's deep-groove ball bearing with clearance (Table 2, Eq. 19-23)."""

    inner_radius_m: float = 10e-3
    """r_i (Table 2)."""
    outer_radius_m: float = 23.5e-3
    """r_o (Table 2)."""
    width_m: float = 14e-3
    """Bearing width (Table 2; not used by the model)."""
    n_balls: int = 10
    """N_b (Table 2)."""
    damping_Ns_per_m: float = 512.64
    """c_b (Table 2): viscous damping of the bearing, used as c_xp = c_yp."""
    hertz_constant_N_per_m1p5: float = 2e8
    """K_b (Table 2: 2e8, printed with unit N/m; Eq. 23 needs N/m^1.5)."""
    clearance_m: float = 10e-6
    """delta_0, initial radial clearance (Section 5.2: 10 um)."""

    def __post_init__(self) -> None:
        if isinstance(self.n_balls, bool) or not isinstance(self.n_balls, int):
            raise ParameterError(f"n_balls must be an integer, got {show_value(self.n_balls)}")
        if not 3 <= self.n_balls <= 64:
            raise ParameterError(f"n_balls = {show_value(self.n_balls)} is out of range: allowed "
                                 "[3, 64]")
        _check("inner_radius_m", self.inner_radius_m, 0.0)
        _check("outer_radius_m", self.outer_radius_m, self.inner_radius_m)
        _check("width_m", self.width_m, 0.0)
        _check("damping_Ns_per_m", self.damping_Ns_per_m, 0.0, lo_open=False)
        _check("hertz_constant_N_per_m1p5", self.hertz_constant_N_per_m1p5, 0.0)
        _check("clearance_m", self.clearance_m, 0.0, limits.MAX_CLEARANCE_M, lo_open=False)

    @property
    def cage_speed_ratio(self) -> float:
        """omega_c / omega_inner = r_i / (r_i + r_o), Eq. 22."""
        return self.inner_radius_m / (self.inner_radius_m + self.outer_radius_m)


@dataclass(frozen=True)
class LinearSupport:
    """The driven gear's linear support (Section 3): not given by the paper.

    Stiffness 1e8 N/m: a shaft-and-bearing support an order stiffer than the driving ball
    bearing's tangent stiffness under the mesh load; damping as the driving bearing's c_b.
    """

    stiffness_x_N_per_m: float = 1e8
    stiffness_y_N_per_m: float = 1e8
    damping_x_Ns_per_m: float = 512.64
    damping_y_Ns_per_m: float = 512.64

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            lo_open = f.name.startswith("stiffness")
            _check(f.name, getattr(self, f.name), 0.0, lo_open=lo_open)


@dataclass(frozen=True)
class Loads:
    """The parameter set's nominal operating point (Table 1, Eq. 31-32) and gravity.

    These are the means a model is linearised and started at (the classic model's bearing
    stiffness, the static equilibrium). The operating conditions of a run are a
    :class:`twin.drives.Drive`, whose defaults are these values and which
    ``Drive.from_params`` builds from them.
    """

    speed_rpm: float = 1000.0
    """Driving gear speed omega_p."""
    input_torque_mean_Nm: float = 300.0
    """T_o1 (Table 1)."""
    input_torque_amplitude_Nm: float = 100.0
    """T_a1 (Table 1), Eq. 31: T_1 = T_o1 + T_a1 sin(omega_p t)."""
    load_torque_mean_Nm: float = 300.0
    """T_o2 (Table 1)."""
    load_torque_amplitude_Nm: float = 100.0
    """T_a2 (Table 1), Eq. 32: T_2 = T_o2 + T_a2 sin(z_g/z_p omega_p t) as printed."""
    gravity_m_per_s2: float = 9.81
    gravity_direction_deg: float = -90.0
    """Direction of gravity in the x-y plane, from +x (the centre line, pinion to gear)
    counter-clockwise: the paper's Eq. 28 puts -m g on the y lines, so -90 deg."""

    def __post_init__(self) -> None:
        check_operating_point(self)
        _check("gravity_m_per_s2", self.gravity_m_per_s2, 0.0, limits.MAX_GRAVITY_M_PER_S2,
               lo_open=False)
        _check("gravity_direction_deg", self.gravity_direction_deg, -360.0, 360.0, False, False)


@dataclass(frozen=True)
class Solver:
    """Numerical settings: the stepper's step (twin/integrate.py) and the stiffness tables.

    Not part of a parameter set (they describe how, not what, is computed): pass one to
    ``twin.model.build_model(params, solver=...)``; ``simulate`` steps with the model's.
    """

    max_step_s: float = 25e-6
    """Largest RK4 step; steps are also cut at tooth-contact switching instants."""
    stiffness_table_points: int = 401
    """Samples of the single-tooth compliance curve over the roll angle."""
    quadrature_nodes: int = 160
    """Gauss-Legendre nodes per profile segment in the potential-energy integrals."""

    def __post_init__(self) -> None:
        _check("max_step_s", self.max_step_s, 1e-8, 1e-3)
        if not 16 <= self.stiffness_table_points <= 100000:
            raise ParameterError("stiffness_table_points is out of range: allowed [16, 100000]")
        if not 8 <= self.quadrature_nodes <= 4000:
            raise ParameterError("quadrature_nodes is out of range: allowed [8, 4000]")


_GROUPS = {"gears": GearPair, "bearing": BallBearing, "driven_support": LinearSupport,
           "loads": Loads}
_RETIRED_GROUPS = ("solver", "estimator")
"""Groups that older parameter files carry but a parameter set no longer holds: the numerics
(``Solver``, now passed to ``build_model``) and the UKF tuning (now the estimator's own
settings, twin/estimator_tuning.py). ``from_dict`` skips them, so that the shipped recordings'
true_parameters.json still load."""


@dataclass(frozen=True)
class SystemParams:
    """A named, frozen parameter set: the plant's physics and its nominal operating point.

    Parameters
    ----------
    name : str
        Name of the set (``song2025`` for :func:`twin.parameter_sets.song2025`).
    gears, bearing, driven_support, loads
        The groups; their defaults are the song2025 values.
    """

    name: str = "song2025"
    gears: GearPair = field(default_factory=GearPair)
    bearing: BallBearing = field(default_factory=BallBearing)
    driven_support: LinearSupport = field(default_factory=LinearSupport)
    loads: Loads = field(default_factory=Loads)

    @property
    def solver(self) -> Solver:
        """Deprecated: the default numerics. Pass a :class:`Solver` to ``build_model`` and read
        ``model.solver`` instead; kept for code that still reads ``params.solver``."""
        return Solver()

    def replace(self, **changes: object) -> SystemParams:
        """Copy with dotted-name changes, e.g. ``replace(**{"bearing.clearance_m": 2e-5})``."""
        groups: dict[str, dict[str, object]] = {}
        top: dict[str, object] = {}
        for key, value in changes.items():
            if "." in key:
                group, name = key.split(".", 1)
                groups.setdefault(group, {})[name] = value
            else:
                top[key] = value
        for group, vals in groups.items():
            if group not in self._groups():
                raise ParameterError(f"unknown parameter group {group!r}: allowed "
                                     f"{sorted(self._groups())}")
            top[group] = dataclasses.replace(getattr(self, group), **vals)
        return dataclasses.replace(self, **top)

    @classmethod
    def _groups(cls) -> dict[str, type]:
        return dict(_GROUPS)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: object) -> SystemParams:
        """The set a parameter file holds; any malformed part is a one-line ParameterError.

        Groups missing from ``data`` take the song2025 values; an unknown group or parameter
        is an error (a typo must not silently give the defaults); the retired groups
        ``solver`` and ``estimator`` of older files are skipped (see ``_RETIRED_GROUPS``).
        """
        if not isinstance(data, dict):
            raise ParameterError("a parameter file must hold a JSON object of groups, got "
                                 f"{type(data).__name__}")
        kinds = cls._groups()
        unknown = sorted(k for k in data
                         if k not in kinds and k != "name" and k not in _RETIRED_GROUPS)
        if unknown:
            raise ParameterError(f"unknown parameter groups [{show_names(unknown)}]: allowed "
                                 f"{sorted(kinds)} (and name)")
        name = data.get("name", "custom")
        if not isinstance(name, str):
            raise ParameterError(f"name must be a string, got {type(name).__name__}")
        kwargs: dict[str, object] = {"name": name}
        for key, kind in kinds.items():
            if key not in data:
                continue
            group = data[key]
            if not isinstance(group, dict):
                raise ParameterError(f"parameter group {key!r} must be a JSON object, got "
                                     f"{'null' if group is None else type(group).__name__}")
            known = {f.name for f in dataclasses.fields(kind)}
            unknown_names = set(group) - known
            if unknown_names:
                raise ParameterError(f"unknown parameters in {key}: "
                                     f"[{show_names(sorted(unknown_names))}]")
            try:
                kwargs[key] = kind(**group)
            except TypeError as exc:  # e.g. a value a comparison cannot take
                raise ParameterError(f"invalid parameters in {key}: {exc}") from None
        return cls(**kwargs)  # type: ignore[arg-type]


def song2025() -> SystemParams:
    """Tables 1-2 of Song et al. 2025 (see :func:`twin.parameter_sets.song2025`)."""
    from .parameter_sets import song2025 as _song2025

    return _song2025()


def load_parameters(name_or_path: str) -> SystemParams:
    """A named set or a JSON parameter file (see :func:`twin.parameter_sets.load_parameters`)."""
    from .parameter_sets import load_parameters as _load

    return _load(name_or_path)
