"""The CLI's waits grow with the discovery time the graph shows, and each message names the wait that ran out."""

from __future__ import annotations

import pytest

from smart_control.waits import MAX_FACTOR, NOMINAL, Waits, not_answered, not_discovered, not_running


def test_an_unloaded_graph_gets_the_timeout_and_a_loaded_one_more_up_to_a_bound():
    w = Waits(3.0)
    assert w.discovery_wait(None) == 3.0  # nothing seen yet: only --timeout
    assert w.discovery_wait(0.1) == 3.0  # seen fast: no more than --timeout
    assert w.discovery_wait(2 * NOMINAL) == pytest.approx(6.0)  # seen twice as slowly: twice the wait
    assert w.discovery_wait(100.0) == pytest.approx(3.0 * MAX_FACTOR)
    assert w.call_wait(0.0) == 3.0 and w.call_wait(4 * NOMINAL) == pytest.approx(12.0)


def test_the_messages_say_what_was_slow():
    down = not_running('/smart/move_to', 3.0)
    assert 'no node of the SMART graph was discovered within 3.0 s' in down and 'give --timeout more' in down
    slow = not_discovered('/smart/move_to', 'supervisor', 1.2, 7.2, ['supervisor', 'vision'])
    assert 'although the graph is running' in slow and 'discovered after 1.2 s' in slow
    assert 'the supervisor node serves it and was discovered' in slow and 'graph running?' not in slow
    missing = not_discovered('/smart/move_to', 'supervisor', 0.3, 3.0, ['vision', 'camera'])
    assert 'the supervisor node that serves it was not discovered (nodes: camera, vision)' in missing
    call = not_answered('/smart/stop', 'supervisor', 0.4, 3.0, 'the request')
    assert 'discovered after 0.4 s' in call and 'the request was not answered within 3.0 s' in call
