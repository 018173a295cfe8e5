"""The keep-alive rule and the silence deadline (smart_common.motion)."""

from __future__ import annotations

import math

from smart_common.motion import STOP, LastMove, Verdict, classify, silence_deadline, stale_window

FORWARD = 1
PLAYING = LastMove(7, True)
ENDED = LastMove(7, False, 50.0)


def test_walking_command_with_the_sequence_being_played_is_a_keepalive():
    assert classify(FORWARD, 3, 7, PLAYING, 10.0) is Verdict.KEEPALIVE
    # Its other fields are not compared.
    assert classify(4, 1, 7, PLAYING, 10.0) is Verdict.KEEPALIVE


def test_sequence_zero_stop_zero_steps_and_other_sequences_are_commands():
    assert classify(FORWARD, 3, 0, LastMove(0, True), 10.0) is Verdict.COMMAND
    assert classify(STOP, 0, 7, PLAYING, 10.0) is Verdict.COMMAND
    assert classify(FORWARD, 0, 7, PLAYING, 10.0) is Verdict.COMMAND
    assert classify(FORWARD, 3, 8, PLAYING, 10.0) is Verdict.COMMAND
    assert classify(FORWARD, 3, 1, LastMove(), 10.0) is Verdict.COMMAND


def test_the_waiting_command_is_kept_alive_and_a_move_about_to_be_preempted_is_not_refreshed():
    assert classify(FORWARD, 3, 9, PLAYING, 10.0, queued=9) is Verdict.KEEPALIVE_QUEUED
    assert classify(FORWARD, 3, 7, PLAYING, 10.0, queued=9) is Verdict.LATE
    assert classify(FORWARD, 3, 8, PLAYING, 10.0, queued=9) is Verdict.COMMAND


def test_a_late_keepalive_is_dropped_within_the_window_then_counts_as_a_new_command():
    assert classify(FORWARD, 3, 7, ENDED, 52.9, window=3.0) is Verdict.LATE
    assert classify(FORWARD, 3, 7, ENDED, 53.0, window=3.0) is Verdict.LATE
    assert classify(FORWARD, 3, 7, ENDED, 53.01, window=3.0) is Verdict.COMMAND
    assert stale_window(1.5) == 1.5 and stale_window(0.0) == 3.0
    assert PLAYING.ended(60.0) == LastMove(7, False, 60.0) and ENDED.ended(60.0) == ENDED


def test_silence_deadline_never_within_the_first_cycle_and_off_at_zero():
    assert silence_deadline(10.0, 10.0, 1.92, 3.0) == 13.0
    assert silence_deadline(10.0, 10.0, 1.92, 1.0) == 11.92
    assert silence_deadline(15.0, 10.0, 1.92, 1.0) == 16.0
    assert silence_deadline(10.0, 10.0, 1.92, 0.0) == math.inf
