"""Digital twin of a spur gear pair on ball bearings (Song et al. 2025, Machines 13, 230).

The notebook surface is lazy, so that ``import twin`` (and ``twin.signals``) stays cheap: the
compiled model, numba and scipy load on the first use of one of these names.

- :func:`simulate` -- a drive through the model, as a :class:`SimulationResult`;
- :func:`song2025` -- the paper's parameter set; :class:`Drive` -- the operating conditions;
- :func:`replay` -- the virtual sensor over a recorded MCAP file;
- :class:`VirtualSensor` -- the UKF virtual sensor itself.

Examples
--------
>>> import twin
>>> result = twin.simulate(twin.song2025(), twin.Drive(speed_rpm=2000.0), duration_s=0.05)
>>> sorted(result.keys())[:3]
['a_xg', 'a_xp', 'a_yg']
"""

from __future__ import annotations

__version__ = "0.1.0"

_LAZY = {
    "simulate": ("twin.api", "simulate"),
    "replay": ("twin.api", "replay"),
    "ReplayResult": ("twin.api", "ReplayResult"),
    "SimulationResult": ("twin.simulation", "SimulationResult"),
    "song2025": ("twin.parameter_sets", "song2025"),
    "Drive": ("twin.drives", "Drive"),
    "SystemParams": ("twin.params", "SystemParams"),
    "load_parameters": ("twin.params", "load_parameters"),
    "VirtualSensor": ("twin.estimator", "VirtualSensor"),
}
__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'twin' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
