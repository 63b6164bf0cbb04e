"""The ``twin`` command. Each subcommand lives in its own module of this package.

This package is the one place where ``twin`` (physics, estimator, loop) and ``bridges``
(Zenoh, MCAP, Rerun) are wired together.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand name -> module of this package; each module defines add_parser(subparsers) and
# run(args) -> int
COMMANDS = {
    "tvms": "tvms",
    "simulate": "simulate",
    "record": "record",
    "inspect": "inspect_cmd",
    "study": "study",
    "plant": "plant",
    "run": "run",
    "replay": "replay",
    "demo": "demo",
    "fleet": "fleet",
    "status": "status",
}


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class OneLineErrorParser(argparse.ArgumentParser):
    """Bad arguments give one line on stderr (not the whole usage) and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _load(name: str):
    try:
        return importlib.import_module(f"{__name__}.{COMMANDS[name]}")
    except ModuleNotFoundError as exc:
        if exc.name == f"{__name__}.{COMMANDS[name]}":
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="twin",
        description="Digital twin of a spur gear pair on ball bearings (Song et al. 2025).",
    )
    from twin import __version__

    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND",
                                parser_class=OneLineErrorParser)
    for name in COMMANDS:
        module = _load(name)
        if module is not None:
            module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    module = _load(args.command)
    try:
        return int(module.run(args) or 0)
    except CliError as exc:
        print(f"twin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # ParameterError and friends: bad input, not a crash
        print(f"twin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"twin {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
