"""The dashboard's record button against a real recorder: idle → recording → stopped, and the page shows it."""

from __future__ import annotations

import json
from pathlib import Path
import urllib.request

import pytest
from smart_harness import wait_until, write_robots

from smart_common import topics
from smart_record import bag

pytestmark = pytest.mark.graph
ROOT = Path(__file__).resolve().parent.parent


def call(url: str, body: dict | None = None) -> tuple[int, dict]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(req, timeout=10) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_the_record_button_starts_and_stops_the_recorder(graph, tmp_path):
    robots = write_robots(tmp_path / 'robots.yaml')
    cfg = ROOT / 'config' / 'dashboard.yaml'
    dash = graph.start('dashboard', ['dashboard', '--ros-args', '--params-file', str(cfg),
                                     '-p', 'port:=0', '-p', f'robots_file:={robots}'], ready_output=r'dashboard at http://')
    url = dash.wait_for_output(r'dashboard at (http://\S+/)').group(1)
    assert call(url + 'api/recording')[1]['state'] == 'absent'
    assert call(url + 'api/recording', {'action': 'start'})[0] == 503
    page = urllib.request.urlopen(url, timeout=10).read().decode()
    assert 'id="record"' in page and '/static/recording.js' in page

    out = tmp_path / 'from-the-page'
    graph.start('recorder', ['recorder', '--ros-args', '-p', f'output:={out}', '-p', 'autostart:=false'],
                services=[topics.RECORDER_START])
    wait_until(lambda: call(url + 'api/recording')[1]['state'] == 'idle', 20, 'the page to see an idle recorder',
               interval=0.2)
    status, answer = call(url + 'api/recording', {'action': 'start'})
    assert status == 200 and answer['ok'], answer
    wait_until(lambda: call(url + 'api/recording')[1]['state'] == 'recording', 10, 'recording', interval=0.2)
    assert call(url + 'api/recording')[1]['path'] == str(out)
    # stopped from the page, the recording is closed: summary, footer, metadata
    status, answer = call(url + 'api/recording', {'action': 'stop'})
    assert status == 200 and answer['ok'] and 'stopped' in answer['message'], answer
    wait_until(lambda: call(url + 'api/recording')[1]['state'] == 'stopped', 10, 'stopped', interval=0.2)
    assert bag.is_complete(next(out.glob('*.mcap')))
    assert bag.read_metadata(out)['version'] == 9
    assert call(url + 'api/recording', {'action': 'pause'})[0] == 400
