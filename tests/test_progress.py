"""The progress protocol: ``progress(done, total, message=None)`` and its stages."""

import pytest

from zerodyn.progress import notify, stage


def record():
    seen = []
    return seen, lambda done, total, message=None: seen.append((done, total, message))


def test_notify_clips_and_skips_none():
    seen, cb = record()
    notify(None, 3, 10)                     # silent: nothing to call
    notify(cb, 12, 10, "x")
    notify(cb, -1, 10)
    assert seen == [(10, 10, "x"), (0, 10, None)]


def test_stages_fill_their_share_and_keep_messages():
    seen, cb = record()
    first = stage(cb, 0, 400, 1000, "simulate")
    second = stage(cb, 400, 1000, 1000, "poles")
    for k in range(5):
        first(k, 4)
    second(1, 3, "sampled")
    second(3, 3)
    assert seen == [(0, 1000, "simulate"), (100, 1000, "simulate"),
                    (200, 1000, "simulate"), (300, 1000, "simulate"),
                    (400, 1000, "simulate"), (600, 1000, "sampled"),
                    (1000, 1000, "poles")]


def test_nested_stage_and_zero_total():
    seen, cb = record()
    inner = stage(stage(cb, 500, 1000, 1000), 0, 10, 10)
    inner(5, 10)
    inner(0, 0)                             # an empty stage reports its start
    assert seen == [(750, 1000, None), (500, 1000, None)]
    assert stage(None, 0, 1, 1) is None


def test_stage_outside_the_total_is_refused():
    with pytest.raises(ValueError, match="0..10"):
        stage(lambda *a: None, 5, 11, 10)
