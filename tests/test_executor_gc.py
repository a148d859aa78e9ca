"""A worker takes what it holds before its first segment out of the collector's sight, once
(`pipeline.run.executor._freeze_imports`), and a frozen process still collects what it makes
afterwards."""

from __future__ import annotations

import gc

from pipeline.run import executor


def test_a_worker_freezes_its_imports_once_and_still_collects_later_garbage(monkeypatch):
    monkeypatch.setattr(executor, "_imports_frozen", False)
    try:
        before = gc.get_freeze_count()
        executor._freeze_imports()
        frozen = gc.get_freeze_count()
        assert frozen > before
        executor._freeze_imports()  # the second segment of the same process: nothing more
        assert gc.get_freeze_count() <= frozen

        class Node:
            pass

        a, b = Node(), Node()
        a.other, b.other = b, a  # a cycle made after the freeze
        del a, b
        assert gc.collect() >= 2
    finally:
        gc.unfreeze()
