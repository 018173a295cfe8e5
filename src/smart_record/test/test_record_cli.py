"""The ``smart record | replay | report`` verbs: arguments to node command lines, and the report."""

from __future__ import annotations

import argparse
import json

import pytest
from record_samples import world_cdr
from smart_record.cli import add_parsers, run

from smart_common import topics
from smart_record import bag


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='smart')
    add_parsers(parser.add_subparsers(dest='command', required=True))
    return parser.parse_args(list(argv))


def small_recording(path, n: int = 5) -> None:
    store = bag.smart_typestore()
    w = bag.BagWriter(path, store)
    w.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    for i in range(n):
        w.write(topics.WORLD, 10**18 + i * 10**8, world_cdr(store, 10**18 + i * 10**8, i, 0.1 * i))
    w.close()


def test_record_runs_the_recorder_node_with_the_options(tmp_path):
    ran: list[list[str]] = []
    code = run(parse('record', str(tmp_path / 'r'), '--images', 'raw', '--image-rate', '5'), print,
               exec_=lambda argv: ran.append(argv) or 0)
    assert code == 0 and ran[0][0] == 'recorder'
    assert {f'output:={tmp_path / "r"}', 'images:=raw', 'image_rate:=5.0', 'exit_on_error:=true'} <= set(ran[0])


def test_record_refuses_an_existing_folder_and_replay_a_missing_recording(tmp_path):
    said: list[str] = []
    assert run(parse('record', str(tmp_path)), said.append, exec_=lambda argv: 0) == 1
    assert 'exists already' in said[-1]
    assert run(parse('replay', str(tmp_path / 'nothing')), said.append, exec_=lambda argv: 0) == 1
    assert 'not a recording' in said[-1]


def test_replay_passes_rate_start_and_topics(tmp_path):
    small_recording(tmp_path / 'r')
    ran: list[list[str]] = []
    run(parse('replay', str(tmp_path / 'r'), '--rate', '2', '--start', '1.5', '--topics', topics.WORLD, '/a'),
        print, exec_=lambda argv: ran.append(argv) or 0)
    assert ran[0][0] == 'replay' and {'rate:=2.0', 'start:=1.5', 'topics:=[/smart/world,/a]'} <= set(ran[0])


def test_report_writes_its_files_and_prints_the_summary(tmp_path):
    small_recording(tmp_path / 'r')
    said: list[str] = []
    assert run(parse('report', str(tmp_path / 'r'), '--json'), said.append) == 0
    summary = json.loads(said[0])
    assert summary['worlds'] == 5 and summary['robots']['1']['path_length_m'] == pytest.approx(0.4)
    for suffix in ('.arena.png', '.distance.png', '.report.json', '.report.txt'):
        assert (tmp_path / f'r{suffix}').stat().st_size > 0


def test_reindex_says_how_many_messages_it_kept(tmp_path):
    small_recording(tmp_path / 'r')
    said: list[str] = []
    assert run(parse('record', '--reindex', str(tmp_path / 'r')), said.append) == 0
    assert said == [f'{tmp_path / "r"}: 5 messages on 1 topics, complete']


@pytest.mark.parametrize('argv', [('record',), ('record', 'd', '--images', 'gif'), ('replay', 'd', '--rate', 'fast'),
                                  ('report',), ('record', 'd', '--jpeg-quality', 'high')])
def test_bad_arguments_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as err:
        parse(*argv)
    assert err.value.code == 2 and 'usage: smart' in capsys.readouterr().err


def test_record_passes_a_topic_regex_and_the_jpeg_quality(tmp_path):
    ran: list[list[str]] = []
    run(parse('record', str(tmp_path / 'r'), '--topics', '^/smart/world$', '--jpeg-quality', '70'), print,
        exec_=lambda argv: ran.append(argv) or 0)
    assert {'include:=^/smart/world$', 'jpeg_quality:=70', 'images:=jpeg'} <= set(ran[0])


def test_report_and_reindex_of_what_is_no_recording_fail_with_the_reason(tmp_path):
    said: list[str] = []
    (tmp_path / 'notes').mkdir()
    assert run(parse('report', str(tmp_path / 'notes')), said.append) == 1
    assert said[-1].startswith('smart report: ') and 'is not a recording' in said[-1]
    assert run(parse('record', '--reindex', str(tmp_path / 'notes')), said.append) == 1
    assert said[-1].startswith('smart record: ') and 'is not a recording' in said[-1]
    assert not list(tmp_path.glob('notes.*'))  # no report files for it


def test_report_of_a_damaged_recording_fails_with_the_reason(tmp_path):
    small_recording(tmp_path / 'r', n=200)
    mcap_file = next((tmp_path / 'r').glob('*.mcap'))
    data = bytearray(mcap_file.read_bytes())
    data[len(data) // 3:len(data) // 3 + 64] = b'\xee' * 64
    mcap_file.write_bytes(bytes(data))
    said: list[str] = []
    assert run(parse('report', str(tmp_path / 'r')), said.append) == 1
    assert 'is damaged' in said[-1]


def test_a_node_executable_that_is_not_installed_is_named():
    from smart_record.cli import _exec
    from smart_record.exceptions import RecordError

    with pytest.raises(RecordError, match='no-such-smart-node is not on PATH'):
        _exec(['no-such-smart-node', '--ros-args'])
