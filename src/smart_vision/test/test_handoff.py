"""The newest-only slot between the camera's capture thread and vision (no ROS)."""

import threading
import time

from smart_vision.handoff import LatestSlot


def test_newest_only_never_queues():
    slot: LatestSlot[int] = LatestSlot()
    for k in range(5):
        slot.put(k)
    assert slot.take(0.1) == 4
    assert (slot.put_count, slot.dropped) == (5, 4)
    t0 = time.monotonic()
    assert slot.take(0.05) is None  # empty: waits its timeout, no more
    assert 0.04 <= time.monotonic() - t0 < 1.0


def test_take_wakes_on_put_and_on_close():
    slot: LatestSlot[str] = LatestSlot()
    threading.Timer(0.05, slot.put, args=('frame',)).start()
    t0 = time.monotonic()
    assert slot.take(5.0) == 'frame'
    assert time.monotonic() - t0 < 2.0
    threading.Timer(0.05, slot.close).start()
    assert slot.take(5.0) is None and slot.closed
    slot.put('late')
    assert slot.take(0.01) is None and slot.put_count == 1
