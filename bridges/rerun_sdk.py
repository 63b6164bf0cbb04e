"""The Rerun SDK, imported once, with its notice about footer-less files silenced.

The sinks stream ``.rrd`` files without a footer and add it at close (``bridges.sinks``:
the SDK would otherwise keep one manifest entry per chunk in memory for the whole run). The
SDK then warns, on stderr, once per file that the stream carries no manifest, in every
command's output. It reads ``RUST_LOG`` when it is imported, so the filter is set for the
import only; the user's own ``RUST_LOG`` (which Zenoh's log reader honours too) is kept and
restored.
"""

from __future__ import annotations

import os

_KEY = "RUST_LOG"
_QUIET = "re_log_encoding::rrd::file_sink=error"
_user = os.environ.get(_KEY)
os.environ[_KEY] = f"{_user},{_QUIET}" if _user else f"warn,{_QUIET}"
try:
    import rerun as rr
    import rerun.blueprint as rrb
finally:
    if _user is None:
        os.environ.pop(_KEY, None)
    else:
        os.environ[_KEY] = _user

__all__ = ["rr", "rrb"]
