"""Where numba caches the twin's compiled kernels; imported first by every compiling module.

numba's ``cache=True`` checks only the file that defines a function, so a compiled stepper
that inlines the right-hand side of another module would keep running the old physics after
that module changed. The cache directory is therefore keyed by the hash of every twin source
file: any edit recompiles everything once. A user's own NUMBA_CACHE_DIR is respected.

This runs on the first import of a module that compiles (twin.bearing, twin.meshing,
twin.rhs_kernels, twin.model, twin.integrate and whatever imports them), not on ``import
twin``: the light modules (twin.signals, twin.params, bridges.codec) import neither numba nor
hash anything. numba reads the directory when a function is decorated, so a module that
compiles must import this (or a module that does) before its first ``@njit``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from . import __version__

CACHE_DIR: str | None = None
"""The directory configured (None when NUMBA_CACHE_DIR was set or it could not be made)."""


def _configure() -> str | None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(here.glob("*.py")):  # the kernels live in the top-level modules
        digest.update(path.relative_to(here).as_posix().encode())
        digest.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    cache_dir = base / "gear-twin" / f"numba-{__version__}-{digest.hexdigest()[:16]}"
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # numba falls back to __pycache__ next to the sources
    from numba.core import config

    config.CACHE_DIR = str(cache_dir)
    return config.CACHE_DIR


CACHE_DIR = _configure()
