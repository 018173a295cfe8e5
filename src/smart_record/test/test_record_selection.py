"""Which topics the recorder and the Foxglove server take, and the folder of the next recording of a run."""

from __future__ import annotations

import re

import pytest
from smart_record.selection import DEFAULT_EXCLUDE, DEFAULT_INCLUDE, TopicFilter, next_free, regex_reason

from smart_common import topics


def test_the_default_takes_the_graph_but_not_the_debug_image_or_the_recorder_itself():
    wanted = TopicFilter()
    for topic in (topics.WORLD, topics.IMAGE, topics.IMAGE_COMPRESSED, topics.TASKS, topics.DIAGNOSTICS,
                  topics.robot_topic(7, topics.MOTION), topics.robot_topic(12, topics.LINK)):
        assert wanted(topic), topic
    for topic in (topics.VISION_DEBUG_IMAGE, topics.RECORDER_STATUS, '/rosout', '/parameter_events',
                  '/diagnostics_agg', '/other/smart/world', '/smartphone'):
        assert not wanted(topic), topic
    assert (TopicFilter().include, TopicFilter().exclude) == (DEFAULT_INCLUDE, DEFAULT_EXCLUDE)


def test_own_patterns_and_an_empty_exclude():
    only_robots = TopicFilter(r'^/smart/robot_\d+/', '')
    assert only_robots(topics.robot_topic(3, topics.PATH)) and not only_robots(topics.WORLD)
    no_camera = TopicFilter(DEFAULT_INCLUDE, r'/camera/')
    assert no_camera(topics.WORLD) and not no_camera(topics.IMAGE)
    with pytest.raises(re.error):
        TopicFilter('(unclosed')


def test_regex_reason_says_what_is_wrong():
    assert regex_reason(DEFAULT_INCLUDE) is None and regex_reason('') is None
    assert regex_reason('[a-').startswith('is not a regular expression: ')


def test_next_free_numbers_later_recordings_of_a_run(tmp_path):
    run = tmp_path / 'run'
    assert next_free(run) == run
    run.mkdir()
    assert next_free(run) == tmp_path / 'run-2'
    (tmp_path / 'run-2').mkdir()
    (tmp_path / 'run-3').write_text('a file is in the way too')
    assert next_free(run) == tmp_path / 'run-4'
