"""Drive profiles: speed of the driving gear and both torques as functions of time.

A drive is evaluated on a grid of times; the nominal pinion angle is the integral of the speed
(trapezoidal on the grid, exact for the piecewise-linear speeds the stepper assumes between
samples). The paper's fluctuating torques (Eq. 31-32) are phrased in the rotation angle rather
than in omega_p t, so that they stay meaningful when the speed changes:
T_1 = T_o1 + T_a1 sin(phi_p), T_2 = T_o2 + T_a2 sin(phi_g), phi_g = phi_p z_p / z_g
(the driven gear's rotation angle; Eq. 32 prints z_g / z_p, identical for Table 1's 20/20 pair).

Load steps change the transmitted torque: the input torque steps with the load torque (scaled by
the ratio), as a speed-controlled motor would answer, so that the rigid-body mode stays balanced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .limits import MAX_SPEED_RPM, MAX_TORQUE_ABS_NM
from .params import Loads, ParameterError, SystemParams, check_number, check_operating_point

RPM_TO_RAD_S = math.pi / 30.0
__all__ = ["MAX_SPEED_RPM", "RPM_TO_RAD_S", "Drive"]
_NOMINAL = Loads()  # the defaults of an operating point are declared once, in Loads


@dataclass(frozen=True)
class Drive:
    """The operating conditions of a run: speed, torques and load steps over data time.

    Constant speed, or a linear run-up/run-down between two speeds, with the paper's
    fluctuating torques (Eq. 31-32) and optional load steps. Times are data time in seconds
    from the start of the drive. The defaults are the song2025 operating point.

    Examples
    --------
    >>> Drive(speed_rpm=3000.0).speed_rad_s([0.0, 1.0]).round(2).tolist()
    [314.16, 314.16]
    """

    speed_rpm: float = _NOMINAL.speed_rpm
    """Speed at the start (and throughout, unless ``to_speed_rpm`` is set)."""
    to_speed_rpm: float | None = None
    """End speed of a linear ramp from ``ramp_start_s`` to ``ramp_end_s``."""
    ramp_start_s: float = 0.0
    ramp_end_s: float = 0.0
    input_torque_mean_Nm: float = _NOMINAL.input_torque_mean_Nm
    input_torque_amplitude_Nm: float = _NOMINAL.input_torque_amplitude_Nm
    load_torque_mean_Nm: float = _NOMINAL.load_torque_mean_Nm
    load_torque_amplitude_Nm: float = _NOMINAL.load_torque_amplitude_Nm
    gear_ratio: float = 1.0
    """z_g / z_p."""
    load_steps: tuple[tuple[float, float], ...] = field(default_factory=tuple)
    """(time_s, added load torque N m) pairs; each step holds from its time on."""

    def __post_init__(self) -> None:
        check_operating_point(self)
        if self.to_speed_rpm is not None:
            check_number("to_speed_rpm", self.to_speed_rpm, 0.0, MAX_SPEED_RPM, hi_open=False)
            check_number("ramp_start_s", self.ramp_start_s, 0.0, lo_open=False)
            check_number("ramp_end_s", self.ramp_end_s, self.ramp_start_s)
        check_number("gear_ratio", self.gear_ratio, 0.0)
        if not isinstance(self.load_steps, (tuple, list)):
            raise ParameterError("load_steps must be a sequence of (time_s, torque_Nm) pairs")
        for step in self.load_steps:
            if not (isinstance(step, (tuple, list)) and len(step) == 2):
                raise ParameterError(f"a load step must be (time_s, torque_Nm), got {step!r}"[:200])
            check_number("load step time_s", step[0], 0.0, lo_open=False)
            check_number("load step torque_Nm", step[1], -MAX_TORQUE_ABS_NM, MAX_TORQUE_ABS_NM)

    @classmethod
    def from_params(cls, params: SystemParams, speed_rpm: float | None = None,
                    fluctuating: bool = True, **changes: object) -> Drive:
        """The parameter set's nominal drive: its mean torques with Eq. 31-32's fluctuations.

        Parameters
        ----------
        params : SystemParams
            Gives the operating point (``params.loads``) and the gear ratio.
        speed_rpm : float, optional
            Speed instead of the set's.
        fluctuating : bool
            False drops the torque fluctuations (constant torques).
        **changes
            Any other field of the drive (a run-up, load steps, other torques).
        """
        lo = params.loads
        fields = {
            "speed_rpm": lo.speed_rpm if speed_rpm is None else speed_rpm,
            "input_torque_mean_Nm": lo.input_torque_mean_Nm,
            "input_torque_amplitude_Nm": lo.input_torque_amplitude_Nm if fluctuating else 0.0,
            "load_torque_mean_Nm": lo.load_torque_mean_Nm,
            "load_torque_amplitude_Nm": lo.load_torque_amplitude_Nm if fluctuating else 0.0,
            "gear_ratio": params.gears.gear_ratio,
        }
        fields.update(changes)
        return cls(**fields)  # type: ignore[arg-type]

    def speed_rad_s(self, t_s: np.ndarray) -> np.ndarray:
        """Pinion speed (rad/s) at data times ``t_s``."""
        t = np.asarray(t_s, dtype=np.float64)
        w0 = self.speed_rpm * RPM_TO_RAD_S
        if self.to_speed_rpm is None:
            return np.full_like(t, w0)
        w1 = self.to_speed_rpm * RPM_TO_RAD_S
        r = np.clip((t - self.ramp_start_s) / (self.ramp_end_s - self.ramp_start_s), 0.0, 1.0)
        return w0 + (w1 - w0) * r

    def load_step_Nm(self, t_s: np.ndarray) -> np.ndarray:
        """The load torque added by the load steps at data times ``t_s`` (N m)."""
        t = np.asarray(t_s, dtype=np.float64)
        extra = np.zeros_like(t)
        for t_step, d_torque in self.load_steps:
            extra += np.where(t >= t_step, d_torque, 0.0)
        return extra

    def torques_Nm(self, t_s: np.ndarray, phi_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_1, T_2) of Eq. 31-32 on the rotation angle, plus the load steps."""
        extra = self.load_step_Nm(t_s)
        phi = np.asarray(phi_rad, dtype=np.float64)
        t_in = (self.input_torque_mean_Nm + extra / self.gear_ratio
                + self.input_torque_amplitude_Nm * np.sin(phi))
        t_load = (self.load_torque_mean_Nm + extra
                  + self.load_torque_amplitude_Nm * np.sin(phi / self.gear_ratio))
        return t_in, t_load

    def sample(self, t_s: np.ndarray, phi0_rad: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Speed, nominal angle and both torques on a grid of times.

        Parameters
        ----------
        t_s : array_like
            Increasing data times, s.
        phi0_rad : float
            Nominal pinion angle at ``t_s[0]``.

        Returns
        -------
        speed_rad_s, phi_rad, input_torque_Nm, load_torque_Nm : numpy.ndarray
            The angle is the trapezoidal integral of the speed (exact for a linear speed).
        """
        t = np.asarray(t_s, dtype=np.float64)
        w = self.speed_rad_s(t)
        phi = np.empty_like(t)
        phi[0] = phi0_rad
        if t.size > 1:
            phi[1:] = phi0_rad + np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))
        t_in, t_load = self.torques_Nm(t, phi)
        return w, phi, t_in, t_load
