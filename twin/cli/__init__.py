"""The ``twin`` command. Each subcommand lives in its own module of this package.

This package is the one place where ``twin`` (physics, estimator, loop) and ``bridges``
(Zenoh, MCAP, Rerun) are wired together.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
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
    "calibrate": "calibrate",
}


LONG_RUNNING = ("simulate", "study", "replay", "status")
"""Commands whose --help states what SIGINT does (common.INTERRUPT_EPILOG)."""
CLEAN_STOP = ("record", "plant", "run", "demo")
"""Commands that finish their files on SIGINT/SIGTERM (common.CLEAN_STOP_EPILOG)."""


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


def common_options(nested: bool = False) -> argparse.ArgumentParser:
    """The parent parser of every subcommand: ``-v/--verbose`` and ``-q/--quiet``.

    ``nested``: for a sub-subcommand (``twin study paper``), whose defaults must not undo the
    same option given one level up (argparse copies a subparser's defaults over it).
    """
    default = argparse.SUPPRESS if nested else False
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("-v", "--verbose", action="store_true", default=default,
                   help="more detail on stderr (the twin's events, Zenoh's warnings)")
    p.add_argument("-q", "--quiet", action="store_true", default=default,
                   help="no progress bars, status lines or informational output (errors, "
                        "warnings and --json output stay)")
    return p


class _CommonSubparsers:
    """``add_subparsers()`` whose parsers all get :func:`common_options` as a parent (a
    command's own ``-v`` replaces the shared one) and, if long-running, the SIGINT epilog."""

    def __init__(self, action, nested: bool = False) -> None:
        self._action = action
        self._nested = nested

    def add_parser(self, name: str, **kwargs):
        from .common import CLEAN_STOP_EPILOG, INTERRUPT_EPILOG

        kwargs.setdefault("parents", []).append(common_options(self._nested))
        kwargs.setdefault("conflict_handler", "resolve")
        if name in CLEAN_STOP:
            kwargs.setdefault("epilog", CLEAN_STOP_EPILOG)
        elif name in LONG_RUNNING or self._nested:
            kwargs.setdefault("epilog", INTERRUPT_EPILOG)
        parser = self._action.add_parser(name, **kwargs)
        original = parser.add_subparsers

        def add_subparsers(**kw):
            kw.setdefault("parser_class", OneLineErrorParser)
            return _CommonSubparsers(original(**kw), nested=True)

        parser.add_subparsers = add_subparsers  # type: ignore[method-assign]
        return parser

    def __getattr__(self, name: str):
        return getattr(self._action, name)


def command_of(argv: list[str]) -> str | None:
    """The subcommand an argument list names (its first non-option word), if it is one."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``twin`` parser; with ``only``, just that subcommand's module is imported (a
    command starts without importing the other eleven and what they pull in: scipy.signal,
    scipy.optimize, rerun)."""
    parser = OneLineErrorParser(
        prog="twin",
        description="Digital twin of a spur gear pair on ball bearings (Song et al. 2025).",
        epilog="Exit status: 0 done, 2 bad input or arguments (one line on stderr), 130 "
               "interrupted by SIGINT. Every command takes -v/--verbose and -q/--quiet.",
    )
    from twin import __version__

    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    sub = _CommonSubparsers(parser.add_subparsers(dest="command", metavar="COMMAND",
                                                  parser_class=OneLineErrorParser))
    for name in COMMANDS if only is None else (only,):
        module = _load(name)
        if module is not None:
            module.add_parser(sub)
    return parser


def _apply_common_options(args: argparse.Namespace, capture_zenoh_log: bool) -> None:
    import logging

    from .common import OPTIONS

    args.verbose = bool(getattr(args, "verbose", False))
    args.quiet = bool(getattr(args, "quiet", False))
    if args.verbose and args.quiet:
        raise CliError("--verbose and --quiet exclude each other")
    OPTIONS.verbose, OPTIONS.quiet = args.verbose, args.quiet
    OPTIONS.capture_zenoh_log = capture_zenoh_log
    level = logging.INFO if args.verbose else logging.ERROR if args.quiet else logging.WARNING
    logging.basicConfig(level=level, format="%(name)s: %(message)s", stream=sys.stderr)
    logging.getLogger().setLevel(level)


def _output(args: argparse.Namespace):
    """Where informational prints go: nowhere with --quiet (unless --json asked for them)."""
    stack = contextlib.ExitStack()
    if args.quiet and not getattr(args, "json", False):
        stack.enter_context(contextlib.redirect_stdout(stack.enter_context(open(os.devnull, "w"))))
    return stack


def main(argv: list[str] | None = None) -> int:
    """The ``twin`` command. Called without ``argv`` (a real command line), it also reads
    Zenoh's log to explain refused connections (it takes over descriptor 1 for that)."""
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=command_of(words))
    args = parser.parse_args(words)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    module = _load(args.command)
    try:
        _apply_common_options(args, capture_zenoh_log=argv is None)
        with _output(args):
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
    except BrokenPipeError:
        # the reader of stdout left (`twin ... --json | head`): nothing more to tell it, and
        # no traceback at exit either, when Python flushes stdout into the closed pipe
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by it


if __name__ == "__main__":
    sys.exit(main())
