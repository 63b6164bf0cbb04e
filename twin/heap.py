"""The cyclic garbage collector kept off the objects that outlive a run of the loop.

CPython's full collection (generation 2) walks every tracked object of the process with the
GIL held, so it stops every thread. A twin's process holds about a million long-lived objects
before its first block (numba's compiled modules, Zenoh, Rerun, the model), and a full
collection over them took 79 ms at 6000 rpm (yardstick 106 ms), once every few seconds of
data: the loop, barely ahead of real time there, then took up to 0.5 s to catch up, and that
pause alone was the 6000 rpm p99 latency (58 ms where the rest of the run stayed below 35).

:func:`frozen_heap` moves everything alive at the start of a run into the permanent
generation (:func:`gc.freeze`), so later collections scan only what the run itself keeps,
and gives it back at the end (:func:`gc.unfreeze`) so that nothing is pinned for good.
Acyclic garbage is freed by reference counting as ever; a cycle among the frozen objects that
becomes garbage during the run is collected after it. Nested or concurrent runs (several loops
in one process) share one freeze, released by the last to finish.
"""

from __future__ import annotations

import contextlib
import gc
import threading
from collections.abc import Iterator

__all__ = ["frozen_heap"]

_lock = threading.Lock()
_holders = 0


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """While inside, the objects alive on entry are left out of the cyclic collector's
    scans."""
    global _holders
    with _lock:
        if _holders == 0:
            gc.freeze()
        _holders += 1
    try:
        yield
    finally:
        with _lock:
            _holders -= 1
            if _holders == 0:
                gc.unfreeze()
