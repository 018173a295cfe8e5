"""The supervisor's freshness watchdog (pure)."""

from __future__ import annotations

import pytest

from smart_control.freshness import FreshnessWatchdog


def test_fires_once_per_outage_after_the_timeout():
    w = FreshnessWatchdog(0.25)
    assert not w.due(100.0)  # no world yet: nothing to call stale
    w.on_world(False, 1, 10.0)
    assert not w.due(10.25)
    assert w.due(10.26)
    assert not w.due(11.0)  # once
    w.on_world(False, 2, 11.1)
    assert not w.due(11.3)
    assert w.due(11.4) and w.outages == 2


def test_stale_worlds_and_repeated_frames_are_not_fresh():
    w = FreshnessWatchdog(0.25)
    w.on_world(False, 5, 0.0)
    w.on_world(True, 6, 0.2)  # vision's stale republish
    w.on_world(False, 5, 0.2)  # the same frame again
    assert w.fresh_at == 0.0
    assert w.due(0.3)


def test_zero_timeout_is_off():
    w = FreshnessWatchdog(0.0)
    w.on_world(False, 1, 0.0)
    assert not w.due(1e9)


def test_a_late_world_leaves_less_of_the_timeout_down_to_the_floor():
    w = FreshnessWatchdog(0.25, floor=0.1)  # floor given: the default is 0.15
    w.on_world(False, 1, 10.0, latency=0.05)  # captured 50 ms ago: stale 250 ms after the capture
    assert not w.due(10.19) and w.due(10.21)
    w.on_world(False, 2, 20.0, latency=0.4)  # very late: still the floor after its arrival
    assert not w.due(20.09) and w.due(20.11)


def test_an_implausible_latency_is_ignored():
    w = FreshnessWatchdog(0.25)
    w.on_world(False, 1, 10.0, latency=-3.0)  # the camera's clock is behind ours
    assert not w.due(10.24) and w.due(10.26)
    w.on_world(False, 2, 20.0, latency=7.0)  # or ahead
    assert not w.due(20.24) and w.due(20.26)


def test_remaining_says_when_to_look_again_and_nothing_when_there_is_nothing_to_say():
    w = FreshnessWatchdog(0.25)
    assert w.remaining(0.0) is None  # no fresh world yet: no timer needed
    assert w.on_world(False, 1, 10.0) and not w.on_world(False, 1, 10.1)  # fresh, then the same frame again
    assert w.remaining(10.1) == pytest.approx(0.15)
    assert w.remaining(10.3) == 0.0 and w.due(10.3)
    assert w.remaining(10.4) is None  # said once for this outage
    assert FreshnessWatchdog(0.0).remaining(1.0) is None  # off
