"""Servo neutral errors: an untrimmed robot walks in a curve; the compensating offsets walk it straight."""

from __future__ import annotations

from dataclasses import replace
import json
import math
from pathlib import Path
import urllib.error
import urllib.request

import pytest

from smart_common import protocols
from smart_common.calibration import Calibration
from smart_common.robot_config import RobotConfig, load_robots
from smart_sim.drive import move_bytes
from smart_sim.exceptions import ScenarioError, SimError
from smart_sim.robot import SERVO_US_PER_DEG, draw_servo_errors
from smart_sim.runtime import SimConfig, Simulator

ROBOTS = '''robots:
  - {id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://127.0.0.1:0", baud: 9600, protocol: pololu}
  - {id: 2, kind: robot3l, marker_id: 2, serial_url: "socket://127.0.0.1:0", baud: 9600, protocol: mini_ssc}
'''


def files(tmp_path: Path, robot1: str = '', robot2: str = '') -> tuple[str, str]:
    robots = tmp_path / 'robots.yaml'
    robots.write_text(ROBOTS)
    scenario = tmp_path / 'walk.yaml'
    scenario.write_text('name: walk\nrobots:\n'
                        f'  - {{id: 1, x: 0.3, y: 0.75, theta: 0.0{robot1}}}\n'
                        f'  - {{id: 2, x: 1.7, y: 0.3, theta: 1.57{robot2}}}\n'
                        'obstacles: []\n')
    return str(robots), str(scenario)


def trimmed(robot: RobotConfig, offsets_us: dict[int, float]) -> RobotConfig:
    """The robot as the bridge drives it with these trim offsets (each channel's neutral pulse moved)."""
    cal = robot.description.calibration
    channels = {c: replace(cc, neutral_us=cc.neutral_us + offsets_us.get(c, 0.0)) for c, cc in cal.channels.items()}
    return replace(robot, description=replace(robot.description, calibration=Calibration(channels)))


def walk(sim: Simulator, robot: RobotConfig, cycles: int) -> tuple[float, float, float]:
    """Feed ``cycles`` of FORWARD (the bytes bt_bridge sends) to the simulator core; step until all is done."""
    r = sim.world.robots[robot.id]
    for _, data in move_bytes(robot, 'forward', cycles):
        r.receive(data)
    while sim.world.needs_step:
        sim.world.step()
    return r.x, r.y, r.theta


def straight_line_walk(sim: Simulator, robot: RobotConfig, metres: float = 1.0) -> tuple[float, float]:
    """(forward, sideways) m walked after one lead-in cycle, in the frame of the robot's heading then.

    The lead-in cycle from the stand pose shuffles the feet into the gait (docs/sim.md: a few
    degrees of heading); the straight line is the one the robot faces when it is walking.
    """
    x0, y0, t0 = walk(sim, robot, 1)
    step = robot.description.gait.step_length
    x1, y1, _ = walk(sim, robot, math.ceil(metres / (0.97 * step)))
    dx, dy = x1 - x0, y1 - y0
    return dx * math.cos(t0) + dy * math.sin(t0), -dx * math.sin(t0) + dy * math.cos(t0)


def test_six_degree_errors_curve_a_walk_and_the_compensating_offsets_straighten_it(tmp_path):
    robots, scenario = files(tmp_path)
    robot = load_robots(robots).require(1)
    perfect = Simulator(SimConfig(scenario=scenario, robots_file=robots))
    along0, side0 = straight_line_walk(perfect, robot)
    assert along0 > 0.95 and abs(side0) < 0.015, 'without errors the robot walks straight'

    untrimmed = Simulator(SimConfig(scenario=scenario, robots_file=robots, seed=0, servo_errors=6.0))
    errors = untrimmed.state()['robots'][0]['servo_errors_deg']
    assert max(abs(v) for v in errors.values()) > 4.0 and all(abs(v) <= 6.0 for v in errors.values())
    along, side = straight_line_walk(untrimmed, robot)
    assert along > 0.8 and abs(side) >= 0.10, f'{side:+.3f} m sideways over {along:.2f} m'

    # what a good trim is: the horn's error taken off each channel's pulses
    offsets = {int(c): -v for c, v in untrimmed.state()['robots'][0]['servo_errors_us'].items()}
    assert offsets[0] == pytest.approx(-errors['0'] * SERVO_US_PER_DEG)
    again = Simulator(SimConfig(scenario=scenario, robots_file=robots, seed=0, servo_errors=6.0))
    along, side = straight_line_walk(again, trimmed(robot, offsets))
    assert along > 0.95 and abs(side) <= 0.03, f'{side:+.3f} m sideways over {along:.2f} m'


def test_commanded_to_neutral_a_horn_stands_at_its_error(tmp_path):
    robots, scenario = files(tmp_path, robot1=', servo_errors_deg: {0: 6.0, 1: -3.0, 2: 2.0}')
    sim = Simulator(SimConfig(scenario=scenario, robots_file=robots))
    robot = load_robots(robots).require(1)
    cal = robot.description.calibration
    neutral = {c: cal.joint_to_servo(c, cal.channel(c).zero, robot.protocol).value
               for c in robot.description.channels()}
    sim.world.robots[1].receive(protocols.encode_pose(robot.protocol, neutral))
    while sim.world.needs_step:
        sim.world.step()
    st = sim.state()['robots'][0]
    assert st['servo_errors_deg'] == {str(c): {0: 6.0, 1: -3.0, 2: 2.0}.get(c, 0.0) for c in range(12)}
    joints = st['joints']
    assert joints['0']['joint'] == 'front_left.hip' and joints['0']['pulse_us'] == pytest.approx(1500.0, abs=0.5)
    assert joints['0']['value'] == pytest.approx(math.radians(6.0), abs=1e-3)  # hip: one degree of horn, of joint
    assert joints['1']['value'] == pytest.approx(math.radians(-3.0), abs=1e-3)
    ext = cal.channel(2)
    assert joints['2']['value'] == pytest.approx(2.0 * SERVO_US_PER_DEG / ext.scale, abs=1e-4)  # m of ext
    assert joints['3']['value'] == pytest.approx(0.0, abs=1e-3), 'a servo without error stands at neutral'
    # channel 6 is mirrored (direction -1): its horn error turns the joint the other way
    sim.world.set_servo_errors(1, {6: 4.0})
    assert sim.state()['robots'][0]['joints']['6']['value'] == pytest.approx(math.radians(-4.0), abs=1e-3)


def test_errors_are_drawn_per_robot_from_the_seed_and_the_scenario_wins(tmp_path):
    robots, scenario = files(tmp_path, robot2=', servo_errors_deg: 2.0')
    a = Simulator(SimConfig(scenario=scenario, robots_file=robots, seed=3, servo_errors=6.0)).state()['robots']
    b = Simulator(SimConfig(scenario=scenario, robots_file=robots, seed=3, servo_errors=6.0)).state()['robots']
    c = Simulator(SimConfig(scenario=scenario, robots_file=robots, seed=4, servo_errors=6.0)).state()['robots']
    assert a[0]['servo_errors_deg'] == b[0]['servo_errors_deg'] != c[0]['servo_errors_deg']
    assert max(abs(v) for v in a[0]['servo_errors_deg'].values()) <= 6.0
    assert max(abs(v) for v in a[1]['servo_errors_deg'].values()) <= 2.0, 'the scenario gives robot 2 its own'
    assert list(a[1]['servo_errors_deg'].values()) == pytest.approx(
        list(draw_servo_errors(list(range(9)), 2.0, 3, 2).values()), abs=1e-12)
    none = Simulator(SimConfig(scenario=scenario, robots_file=robots)).state()['robots'][0]
    assert set(none['servo_errors_deg'].values()) == {0.0}, 'no errors unless asked'


@pytest.mark.parametrize('entry, words', [
    (', servo_errors_deg: 40', '0..30'),
    (', servo_errors_deg: {0: 45}', 'within +-30'),
    (', servo_errors_deg: [1, 2]', 'a number'),
    (', servo_errors_deg: {99: 1.0}', 'no servo channel 99'),
])
def test_bad_scenario_errors_name_the_robot_and_field(tmp_path, entry, words):
    robots, scenario = files(tmp_path, robot1=entry)
    with pytest.raises(ScenarioError) as err:
        Simulator(SimConfig(scenario=scenario, robots_file=robots))
    assert words in str(err.value) and 'servo_errors_deg' in str(err.value) and scenario in str(err.value)
    with pytest.raises(SimError, match='servo errors'):
        Simulator(SimConfig(scenario=files(tmp_path)[1], robots_file=robots, servo_errors=31.0))


def test_errors_over_http(tmp_path):
    robots, scenario = files(tmp_path)
    sim = Simulator(SimConfig(scenario=scenario, robots_file=robots, http_port=0, seed=1))
    sim.start()
    base = f'http://127.0.0.1:{sim.http_port}'

    def post(body: dict) -> tuple[int, dict]:
        req = urllib.request.Request(base + '/servo_errors', json.dumps(body).encode(),
                                     {'Content-Type': 'application/json'})
        try:
            with urllib.request.urlopen(req, timeout=5) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as err:
            return err.code, json.loads(err.read())

    try:
        status, answer = post({'robot': 2, 'errors_deg': {'0': 5.0, '4': -2.5}})
        assert status == 200 and answer['servo_errors_deg']['0'] == 5.0 and answer['servo_errors_deg']['4'] == -2.5
        assert answer['servo_errors_deg']['1'] == 0.0
        status, answer = post({'robot': 1, 'random_deg': 6.0})
        assert status == 200 and answer['servo_errors_deg'] == pytest.approx({
            str(k): v for k, v in draw_servo_errors(list(range(12)), 6.0, 1, 1).items()}, abs=1e-12)
        for body, code, words in (({'robot': 9, 'errors_deg': {}}, 404, 'unknown robot'),
                                  ({'robot': 1, 'errors_deg': {'50': 1.0}}, 400, 'no servo channel 50'),
                                  ({'robot': 1, 'errors_deg': {'0': 31.0}}, 400, 'within +-30'),
                                  ({'robot': 1, 'errors_deg': {'x': 1.0}}, 400, 'channel'),
                                  ({'robot': 1}, 400, 'exactly one'),
                                  ({'robot': 1, 'random_deg': -1}, 400, 'random_deg')):
            status, answer = post(body)
            assert status == code and words in answer['error'], (body, answer)
        assert sim.state()['robots'][1]['servo_errors_deg']['0'] == 5.0, 'refused requests change nothing'
        sim.reset(None)
        assert set(sim.state()['robots'][1]['servo_errors_deg'].values()) == {0.0}, 'a reset: the scenario again'
    finally:
        sim.stop()
