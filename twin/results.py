"""Results as named columns with units: ``keys()``, ``units``, ``to_dict()``, ``to_pandas()``.

A simulation's samples and a replay's estimates are tables of equal-length columns over data
time. :class:`Columns` gives them one surface for notebooks; the units are looked up by field
name (:func:`unit_of`), SI throughout.
"""

from __future__ import annotations

import numpy as np

UNITS = {
    "t_s": "s", "t_ns": "ns",
    "vx_p": "m/s", "vy_p": "m/s", "vx_g": "m/s", "vy_g": "m/s", "vs": "m/s",
    "a_xp": "m/s^2", "a_yp": "m/s^2", "a_xg": "m/s^2", "a_yg": "m/s^2",
    "contact_ratio": "1", "contact_ratio_std": "1", "pairs_in_contact": "1", "first_pair": "1",
    "phase_in": "rad", "phase_out": "rad", "phase_in_rate": "rad/s", "phase_out_rate": "rad/s",
    "flank": "1", "drive_penetration_rate": "m/s", "back_penetration_rate": "m/s", "nis": "1",
    "health": "",
}
"""Units of the fields whose name does not end in its unit."""
_SUFFIXES = (("_N_per_m", "N/m"), ("_m_per_s2", "m/s^2"), ("_m_per_s", "m/s"), ("_rad", "rad"),
             ("_deg", "deg"), ("_m", "m"), ("_N", "N"), ("_Nm", "N m"), ("_s", "s"),
             ("_ns", "ns"), ("_hz", "Hz"))


def unit_of(name: str) -> str:
    """The unit of a field, from the table above or the unit its name ends in ("" if none)."""
    if name in UNITS:
        return UNITS[name]
    for suffix, unit in _SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


class Columns:
    """Named columns of equal length; subclasses implement ``keys`` and ``__getitem__``."""

    def keys(self) -> list[str]:
        raise NotImplementedError

    def __getitem__(self, name: str) -> np.ndarray:
        raise NotImplementedError

    def __contains__(self, name: object) -> bool:
        return name in self.keys()

    @property
    def units(self) -> dict[str, str]:
        """Unit of every field (SI; "1" for a pure number)."""
        return {k: unit_of(k) for k in self.keys()}

    def to_dict(self) -> dict[str, np.ndarray]:
        """Every field as a 1-D array (copies)."""
        return {k: np.array(self[k]) for k in self.keys()}

    def to_pandas(self):
        """A pandas DataFrame of the fields, indexed by data time (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas needs pandas: pip install pandas") from None
        d = self.to_dict()
        index = next((k for k in ("t_s", "t_ns") if k in d), None)
        frame = pd.DataFrame(d)
        return frame.set_index(index) if index else frame


class RecordColumns(Columns):
    """Columns over a list of frozen dataclass records (e.g. ``twin.signals.Estimate``)."""

    def __init__(self, records: list, fields: tuple[str, ...]) -> None:
        self._records = records
        self._fields = fields

    def keys(self) -> list[str]:
        return list(self._fields)

    def __len__(self) -> int:
        return len(self._records)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._fields:
            raise KeyError(name)
        return np.array([getattr(r, name) for r in self._records])
