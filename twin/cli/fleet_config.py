"""The fleet file (``FLEET.toml``): which assets ``twin fleet`` runs, and how.

The file is TOML (read with the standard library's ``tomllib``) and is checked against the
JSON Schema in ``docs/fleet.schema.json`` before anything is started, then for what a schema
cannot say (unique asset names, files that exist). Every error is one line naming the key.

Example::

    [zenoh]                       # shared by every twin of the fleet
    config = "zenoh-client.json5" # routers, TLS, credentials (optional)
    connect = ["tcp/127.0.0.1:7447"]
    mode = "client"

    [defaults]                    # any asset key, for every asset that does not set it
    estimator = "ukf"
    out_dir = "fleet-logs"        # one directory per asset below it
    mcap = true

    [[asset]]
    name = "conveyor-1"           # Zenoh prefix gearbox/conveyor-1
    parameters = "calib/conveyor-1.json"
"""

from __future__ import annotations

import json
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "docs" / "fleet.schema.json"
PREFIX_ROOT = "gearbox"
"""Every asset publishes under ``gearbox/<asset name>``."""
ASSET_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
ESTIMATORS = ("ukf", "none")
RESTART_POLICIES = ("on-failure", "always", "never")

FLEET_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://gear-twin.example/fleet.schema.json",
    "title": "gear-twin fleet file (FLEET.toml)",
    "description": "Assets that `twin fleet` starts and supervises, one `twin run` process "
                   "each, and the Zenoh configuration they share.",
    "type": "object",
    "additionalProperties": False,
    "required": ["asset"],
    "properties": {
        "zenoh": {
            "type": "object",
            "additionalProperties": False,
            "description": "Shared by every twin: routers, TLS, credentials.",
            "properties": {
                "config": {"type": "string", "description": "Zenoh JSON5 config file, "
                           "relative to the fleet file"},
                "connect": {"type": "array", "items": {"type": "string"},
                            "description": "endpoints to connect to (routers)"},
                "listen": {"type": "array", "items": {"type": "string"},
                           "description": "endpoints to listen on (rarely wanted in a fleet: "
                                          "two twins cannot listen on one port)"},
                "mode": {"enum": ["peer", "client"]},
            },
        },
        "supervisor": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "restart": {"enum": list(RESTART_POLICIES),
                            "description": "on-failure (default): restart a twin that exits "
                                           "with an error or dies; always; never"},
                "backoff_initial_s": {"type": "number", "exclusiveMinimum": 0,
                                      "maximum": 3600},
                "backoff_max_s": {"type": "number", "exclusiveMinimum": 0, "maximum": 86400},
                "stable_after_s": {"type": "number", "minimum": 0, "maximum": 86400,
                                   "description": "a twin that ran this long resets its "
                                                  "back-off"},
                "stop_timeout_s": {"type": "number", "exclusiveMinimum": 0, "maximum": 600,
                                   "description": "SIGTERM to SIGKILL when stopping"},
            },
        },
        "defaults": {"allOf": [{"$ref": "#/$defs/asset_settings"}],
                     "unevaluatedProperties": False,
                     "description": "settings for every asset that does not set them"},
        "asset": {
            "type": "array",
            "minItems": 1,
            "items": {
                "allOf": [{"$ref": "#/$defs/asset_settings"}],
                "type": "object",
                "required": ["name"],
                "unevaluatedProperties": False,
                "properties": {
                    "name": {"type": "string", "pattern": ASSET_NAME.pattern,
                             "description": "asset name; its Zenoh prefix is "
                                            f"{PREFIX_ROOT}/<name>"},
                },
            },
        },
    },
    "$defs": {
        "asset_settings": {
            "type": "object",
            "properties": {
                "parameters": {"type": "string", "description": "parameter set name or "
                               "JSON file (the asset's calibration)"},
                "estimator": {"enum": list(ESTIMATORS)},
                "out_dir": {"type": "string", "description": "root of the per-asset "
                            "directories"},
                "mcap": {"type": "boolean", "description": "log to MCAP"},
                "rrd": {"type": "boolean", "description": "log to a Rerun .rrd"},
                "state_rate_hz": {"type": "number", "exclusiveMinimum": 0.01, "maximum": 1e4,
                                  "description": "as twin run --state-rate-hz"},
                "stale_after_s": {"type": "number", "exclusiveMinimum": 0.01,
                                  "maximum": 3600,
                                  "description": "as twin run --stale-after-s"},
                "tuning": {"type": "object",
                           "additionalProperties": {"type": ["string", "number", "boolean",
                                                             "array"]},
                           "description": "settings of the UKF virtual sensor, as twin run "
                                          "--tuning NAME=VALUE (fields of "
                                          "twin.estimator_tuning.EstimatorTuning); an "
                                          "asset's table is merged over the defaults'"},
                "extra_args": {"type": "array", "items": {"type": "string"},
                               "description": "more `twin run` arguments, e.g. "
                                              "[\"--split-s\", \"600\"]"},
            },
        },
    },
}


class FleetConfigError(ValueError):
    """The fleet file is unreadable or invalid (one line, naming the key)."""


@dataclass(frozen=True)
class ZenohSettings:
    config: Path | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    mode: str | None = None

    def args(self) -> list[str]:
        """The ``twin`` command-line arguments that give a process this configuration."""
        out: list[str] = []
        if self.config is not None:
            out += ["--zenoh-config", str(self.config)]
        for e in self.connect:
            out += ["--connect", e]
        for e in self.listen:
            out += ["--listen", e]
        if self.mode is not None:
            out += ["--mode", self.mode]
        return out


@dataclass(frozen=True)
class SupervisorSettings:
    restart: str = "on-failure"
    backoff_initial_s: float = 1.0
    backoff_max_s: float = 60.0
    stable_after_s: float = 30.0
    stop_timeout_s: float = 20.0


@dataclass(frozen=True)
class AssetConfig:
    name: str
    parameters: str = "song2025"
    estimator: str = "ukf"
    out_dir: Path = Path("fleet-logs")
    mcap: bool = True
    rrd: bool = False
    state_rate_hz: float = 100.0
    stale_after_s: float = 1.0
    tuning: tuple[str, ...] = ()
    """``NAME=VALUE`` settings of the virtual sensor, checked when the file is read."""
    extra_args: tuple[str, ...] = ()

    @property
    def prefix(self) -> str:
        return f"{PREFIX_ROOT}/{self.name}"

    @property
    def directory(self) -> Path:
        return self.out_dir / self.name


@dataclass(frozen=True)
class FleetConfig:
    path: Path
    assets: tuple[AssetConfig, ...]
    zenoh: ZenohSettings = field(default_factory=ZenohSettings)
    supervisor: SupervisorSettings = field(default_factory=SupervisorSettings)


def _where(error) -> str:
    parts = [str(p) for p in error.absolute_path]
    return ".".join(parts) if parts else "(top level)"


def _resolve(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p)


def _tuning(path: Path, i: int, settings: dict[str, Any]) -> tuple[str, ...]:
    """An asset's virtual-sensor settings as ``--tuning`` texts, checked now: a bad one is a
    fleet file error, not a twin that fails to start again and again."""
    from twin.estimator_tuning_overrides import tuning_assignments, tuning_with
    from twin.params import ParameterError

    try:
        return tuple(tuning_assignments(tuning_with(settings)))
    except ParameterError as exc:
        raise FleetConfigError(f"{path}: asset.{i}.tuning: {exc}") from None


def parse_fleet(data: dict[str, Any], path: Path) -> FleetConfig:
    """A validated :class:`FleetConfig` from the parsed TOML ``data`` of the file ``path``."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(FLEET_SCHEMA)
    errors = list(validator.iter_errors(data))
    if errors:
        # the deepest error names the key (a bad value inside an asset also leaves the
        # asset's properties "unevaluated" one level up)
        e = max(errors, key=lambda e: len(e.absolute_path))
        raise FleetConfigError(f"{path}: {_where(e)}: {e.message}")
    base = path.parent
    z = data.get("zenoh", {})
    zenoh = ZenohSettings(
        config=_resolve(base, z["config"]) if "config" in z else None,
        connect=tuple(z.get("connect", ())), listen=tuple(z.get("listen", ())),
        mode=z.get("mode"))
    if zenoh.config is not None and not zenoh.config.is_file():
        raise FleetConfigError(f"{path}: zenoh.config: no such file {zenoh.config}")
    if zenoh.config is None and not zenoh.connect and not zenoh.listen:
        raise FleetConfigError(f"{path}: zenoh: give a config file or connect endpoints "
                               "(the twins of a fleet reach their plants through routers)")
    supervisor = SupervisorSettings(**data.get("supervisor", {}))
    if supervisor.backoff_max_s < supervisor.backoff_initial_s:
        raise FleetConfigError(f"{path}: supervisor.backoff_max_s is below "
                               "backoff_initial_s")
    defaults = data.get("defaults", {})
    assets, seen = [], set()
    for i, entry in enumerate(data["asset"]):
        merged = {**defaults, **entry}
        name = merged["name"]
        if name in seen:
            raise FleetConfigError(f"{path}: asset.{i}.name: {name!r} is used twice")
        seen.add(name)
        params = merged.get("parameters", "song2025")
        if params.endswith(".json"):
            resolved = _resolve(base, params)
            if not resolved.is_file():
                raise FleetConfigError(f"{path}: asset.{i}.parameters: no such file "
                                       f"{resolved}")
            params = str(resolved)
        if merged.get("estimator", "ukf") == "ukf":
            tuning = _tuning(path, i, {**defaults.get("tuning", {}), **entry.get("tuning", {})})
        elif entry.get("tuning"):  # the defaults' settings are for the UKF assets
            raise FleetConfigError(f"{path}: asset.{i}.tuning: settings of the UKF virtual "
                                   "sensor, but this asset's estimator is "
                                   f"{merged['estimator']!r}")
        else:
            tuning = ()
        assets.append(AssetConfig(
            name=name, parameters=params, estimator=merged.get("estimator", "ukf"),
            out_dir=_resolve(base, merged.get("out_dir", "fleet-logs")),
            mcap=merged.get("mcap", True), rrd=merged.get("rrd", False),
            state_rate_hz=float(merged.get("state_rate_hz", 100.0)),
            stale_after_s=float(merged.get("stale_after_s", 1.0)), tuning=tuning,
            extra_args=tuple(merged.get("extra_args", ()))))
    return FleetConfig(path=path, assets=tuple(assets), zenoh=zenoh, supervisor=supervisor)


def load_fleet(path: str | Path) -> FleetConfig:
    """Read and validate a fleet file; :class:`FleetConfigError` (one line) if it is bad."""
    p = Path(path)
    if not p.is_file():
        raise FleetConfigError(f"{p}: no such fleet file" if not p.exists()
                               else f"{p}: not a regular file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FleetConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_fleet(data, p.resolve())


def schema_text() -> str:
    """The schema as written to ``docs/fleet.schema.json``."""
    return json.dumps(FLEET_SCHEMA, indent=2) + "\n"
