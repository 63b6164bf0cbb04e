"""The loop keeps the objects alive at its start out of the cyclic collector's scans."""

from __future__ import annotations

import gc
import weakref

from twin.heap import frozen_heap
from twin.loop import TwinLoop
from twin.ports import IterSource


class _Node:
    def __init__(self) -> None:
        self.me = self  # a reference cycle: only the cyclic collector frees it


def _tracked(obj: object, generation: int = 2) -> bool:
    return any(o is obj for o in gc.get_objects(generation=generation))


def test_frozen_heap_hides_what_lived_before_and_gives_it_back_after():
    assert gc.get_freeze_count() == 0
    before = _Node()
    gc.collect()
    assert _tracked(before)
    with frozen_heap():
        frozen = gc.get_freeze_count()
        assert frozen > 0 and not _tracked(before)
        with frozen_heap():  # nested (a second loop in the process): one freeze
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen
        during = _Node()
        gc.collect()
        assert _tracked(during)  # what the run makes is collected as ever
        ref = weakref.ref(before)
        del before  # a frozen cycle turned garbage: pinned until the run ends
        gc.collect()
        assert ref() is not None
    assert gc.get_freeze_count() == 0
    gc.collect()  # ... and collected after it
    assert ref() is None


def test_a_loop_run_holds_the_freeze_and_releases_it():
    seen = []

    class Sink:
        def write(self, batch) -> None:
            seen.append(gc.get_freeze_count())

        def close(self) -> None:
            pass

    class Tracker:  # never called: no blocks
        pass

    TwinLoop(Tracker(), [Sink()]).run(IterSource([]))
    assert seen and all(n > 0 for n in seen)
    assert gc.get_freeze_count() == 0
