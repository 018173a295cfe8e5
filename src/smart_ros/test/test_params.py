"""smart_ros.params: config dataclasses → ROS parameters (declare, override, refuse, render)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter
import yaml

from smart_ros.param_spec import check_file_values, check_value, param, render_table, render_yaml, specs, validate
from smart_ros.params import ParameterError, declare_config


def _even(value: int) -> str | None:
    return None if value % 2 == 0 else f'must be even, not {value}'


@dataclass
class Demo:
    """A config with one of everything."""

    name: str = param('demo', 'a name')
    rate: float = param(10.0, 'how often', unit='1/s', range=(0.0, None), min_exclusive=True, read_only=False)
    level: int = param(3, 'a level', range=(0, 10), read_only=False)
    mode: str = param('a', 'a mode', choices=('a', 'b'), read_only=False)
    enabled: bool = param(True, 'on or off')
    pair: tuple[int, int] = param((1, 2), 'two integers', range=(0, 255))
    corners: tuple[float, ...] = param((), 'unset unless given', example='[1.0, 2.0]')
    hosts: tuple[str, ...] = param((), 'host names')
    steps: int = param(2, 'an even number', check=_even)


@dataclass(frozen=True)
class Frozen:
    low: float = param(1.0, 'lower', read_only=False)
    high: float = param(2.0, 'upper', read_only=False)

    def __post_init__(self) -> None:
        if self.low > self.high:
            raise ValueError('low must be <= high')


def _node(ros, node_name='demo_node', **overrides):
    return ros.rclpy.create_node(node_name, context=ros.context,
                                 parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


# ---------------------------------------------------------------- pure

def test_specs_infer_kinds_and_defaults():
    s = {x.name: x for x in specs(Demo)}
    assert [x.kind for x in s.values()] == ['str', 'float', 'int', 'str', 'bool', 'int[]', 'float[]', 'str[]', 'int']
    assert s['pair'].length == 2 and s['corners'].length is None
    assert s['corners'].unset and not s['pair'].unset
    assert s['name'].read_only and not s['rate'].read_only


def test_a_field_without_param_or_with_a_bad_default_is_a_type_error():
    @dataclass
    class NoMeta:
        x: int = 1

    @dataclass
    class BadDefault:
        x: int = param(20, 'x', range=(0, 10))

    @dataclass
    class BadType:
        x: dict = param(0, 'x')  # noqa: RUF009 - the type is the point

    with pytest.raises(TypeError, match=r'NoMeta\.x: not declared'):
        specs(NoMeta)
    with pytest.raises(TypeError, match='x must be 0-10, not 20'):
        specs(BadDefault)
    with pytest.raises(TypeError, match='is not bool, int, float, str'):
        specs(BadType)


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('rate', 0.0, 'rate must be positive, not 0.0'),
    ('rate', 'fast', "rate must be a number, not 'fast'"),
    ('rate', float('nan'), 'rate must be finite'),
    ('rate', True, 'rate must be a number, not True'),
    ('level', 11, 'level must be 0-10, not 11'),
    ('level', 2.5, 'level must be an integer, not 2.5'),
    ('mode', 'c', "mode must be one of 'a', 'b', not 'c'"),
    ('enabled', 'yes', "enabled must be true or false, not 'yes'"),
    ('pair', [1, 2, 3], 'pair needs 2 items, got 3'),
    ('pair', [1, 300], 'pair must be 0-255, not 300'),
    ('hosts', [1], 'hosts must be a list of strings'),
    ('steps', 3, 'steps must be even, not 3'),
])
def test_check_value_names_parameter_value_and_reason(name, value, reason):
    spec = next(s for s in specs(Demo) if s.name == name)
    got = check_value(spec, value)
    assert got is not None and got.startswith(reason), got


def test_good_values_pass_and_integers_are_numbers():
    s = {x.name: x for x in specs(Demo)}
    assert check_value(s['rate'], 30) is None
    assert check_value(s['level'], 10) is None and check_value(s['level'], 0) is None
    assert check_value(s['corners'], None) is None
    assert validate(Demo()) == []
    assert validate(Demo(level=-1)) == ['level must be 0-10, not -1']


def test_table_and_yaml_are_rendered_from_the_metadata():
    table = render_table(Demo)
    assert '| `rate` | float | `10.0` | 1/s | > 0 | yes | how often |' in table
    assert '| `level` | int | `3` |  | 0–10 | yes | a level |' in table
    assert '| `corners` | float array | unset |' in table
    text = render_yaml('demo', [Demo], {'rate': 5.0}, 'Demo parameters.')
    doc = yaml.safe_load(text)
    assert doc['demo']['ros__parameters']['rate'] == 5.0  # the file's value is kept
    assert doc['demo']['ros__parameters']['level'] == 3  # a missing one gets the default
    assert 'corners' not in doc['demo']['ros__parameters']
    assert '    # corners: [1.0, 2.0]' in text and '    # how often [1/s; > 0; run time]' in text
    assert check_file_values('demo', [Demo], doc) == []


def test_file_problems_are_reported():
    doc = {'demo': {'ros__parameters': {'rate': -1.0, 'typo': 1, 'name': 'x'}}}
    problems = check_file_values('demo', [Demo], doc)
    assert 'unknown parameter typo' in problems
    assert 'rate must be positive, not -1.0' in problems
    assert 'level missing' in problems
    assert not any('corners' in p for p in problems), 'an unset-by-default parameter may be left out'
    assert check_file_values('other', [Demo], doc) == ['no other: ros__parameters: section']


# ---------------------------------------------------------------- with rclpy

def test_declare_reads_defaults_and_overrides(ros):
    node = _node(ros, rate=25, pair=[3, 4], corners=[1.0, 2.0], name='x')
    cfg = declare_config(node, Demo)
    assert cfg == Demo(name='x', rate=25.0, pair=(3, 4), corners=(1.0, 2.0))
    assert isinstance(cfg.rate, float) and isinstance(cfg.pair, tuple)
    assert cfg.hosts == ()
    with pytest.raises(ParameterUninitializedException):  # declared, typed, unset: as a ROS user expects
        node.get_parameter('hosts')
    d = node.describe_parameter('level')
    assert d.description == 'a level' and not d.read_only
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (0, 10)
    assert node.describe_parameter('name').read_only
    assert node.describe_parameter('rate').additional_constraints == 'unit: 1/s; > 0'
    assert node.describe_parameter('hosts').type == Parameter.Type.STRING_ARRAY.value
    node.destroy_node()


@pytest.mark.parametrize(('overrides', 'match'), [
    ({'rate': 'fast'}, r"node bad: parameter rate = 'fast' refused: rate must be a number, not 'fast'"),
    ({'level': 99}, r'node bad: parameter level = 99 refused: level must be 0-10, not 99'),
    ({'enabled': 1}, r'parameter enabled = 1 refused: enabled must be true or false'),
    ({'steps': 5}, r'steps must be even, not 5'),
    ({'hosts': [1, 2]}, r'parameter hosts refused: hosts must be a string array \(.*INTEGER_ARRAY'),
])
def test_a_bad_value_at_start_is_a_clear_error(ros, overrides, match):
    node = _node(ros, 'bad', **overrides)
    with pytest.raises(ParameterError, match=match):
        declare_config(node, Demo)
    node.destroy_node()


def test_run_time_changes_are_checked_and_applied(ros):
    node = _node(ros)
    cfg = declare_config(node, Demo)
    ok = node.set_parameters([Parameter('rate', value=50), Parameter('mode', value='b')])
    assert all(r.successful for r in ok) and (cfg.rate, cfg.mode) == (50.0, 'b')
    assert isinstance(cfg.rate, float)
    refused = {
        'rate': node.set_parameters([Parameter('rate', value=-1.0)])[0],  # open range: our callback
        'level': node.set_parameters([Parameter('level', value=11)])[0],  # closed range: the descriptor
        'mode': node.set_parameters([Parameter('mode', value='z')])[0],
        'type': node.set_parameters([Parameter('rate', value='x')])[0],
    }
    assert not any(r.successful for r in refused.values())
    assert refused['rate'].reason == 'rate must be positive, not -1.0'
    assert 'level' in refused['level'].reason and 'out of range' in refused['level'].reason
    assert refused['mode'].reason.startswith("mode must be one of 'a', 'b'")
    assert refused['type'].reason == "rate must be a number, not 'x'"
    assert (cfg.rate, cfg.level, cfg.mode) == (50.0, 3, 'b'), 'a refused change changes nothing'
    assert node.get_parameter('rate').value == 50


def test_read_only_parameters_are_refused(ros):
    node = _node(ros)
    cfg = declare_config(node, Demo)
    r = node.set_parameters([Parameter('name', value='other')])[0]
    assert not r.successful and 'read-only' in r.reason and 'name' in r.reason
    assert cfg.name == 'demo' and node.get_parameter('name').value == 'demo'
    atomic = node.set_parameters_atomically([Parameter('rate', value=20.0), Parameter('enabled', value=False)])
    assert not atomic.successful and cfg.rate == 10.0, 'one read-only parameter refuses the whole set'


def test_on_change_hook_sees_the_new_config_and_can_refuse(ros):
    node = _node(ros)
    seen = []

    def hook(new, names):
        seen.append((new.level, names))
        return 'level 7 is unlucky' if new.level == 7 else None

    cfg = declare_config(node, Demo, on_change=hook)
    assert node.set_parameters([Parameter('level', value=5)])[0].successful and cfg.level == 5
    r = node.set_parameters([Parameter('level', value=7)])[0]
    assert not r.successful and r.reason == 'level 7 is unlucky' and cfg.level == 5
    assert seen == [(5, frozenset({'level'})), (7, frozenset({'level'}))]


def test_frozen_config_is_replaced_through_the_hook_and_post_init_refuses(ros):
    node = _node(ros)
    with pytest.raises(TypeError, match='frozen'):
        declare_config(node, Frozen)
    node.destroy_node()
    node = _node(ros, 'frozen_node')
    current = {}
    current['cfg'] = declare_config(node, Frozen, on_change=lambda new, _names: current.update(cfg=new))
    assert node.set_parameters([Parameter('high', value=5.0)])[0].successful
    assert current['cfg'] == Frozen(1.0, 5.0)
    r = node.set_parameters([Parameter('low', value=6.0)])[0]
    assert not r.successful and r.reason == 'low must be <= high' and current['cfg'] == Frozen(1.0, 5.0)
    assert node.set_parameters([Parameter('low', value=4.0)])[0].successful
    assert current['cfg'] == Frozen(4.0, 5.0), 'the next change starts from the last accepted config'


def test_two_configs_on_one_node_keep_to_their_own_parameters(ros):
    @dataclass
    class Other:
        extra: int = param(1, 'another parameter', read_only=False)

    node = _node(ros)
    cfg = declare_config(node, Demo)
    other = declare_config(node, Other)
    ok = node.set_parameters_atomically([Parameter('extra', value=2), Parameter('level', value=4)])
    assert ok.successful and (other.extra, cfg.level) == (2, 4)


def test_the_metadata_part_and_a_core_config_import_without_rclpy(tmp_path):
    import os
    import subprocess
    import sys

    (tmp_path / 'pure_core.py').write_text(
        'from dataclasses import dataclass\n'
        'from smart_ros.param_spec import param\n'
        '@dataclass\n'
        'class CoreConfig:\n'
        "    speed: float = param(0.05, 'walking speed', unit='m/s', range=(0.0, None), min_exclusive=True)\n")
    code = ("import sys; sys.modules['rclpy'] = None\n"  # any import of rclpy now fails
            'import pure_core\n'
            'from smart_ros.param_spec import specs, validate\n'
            "assert [s.name for s in specs(pure_core.CoreConfig)] == ['speed']\n"
            "assert validate(pure_core.CoreConfig(speed=-1.0)) == ['speed must be positive, not -1.0']\n")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60,
                          env={**os.environ, 'PYTHONPATH': ':'.join([str(tmp_path), *sys.path])})
    assert done.returncode == 0, done.stderr


def test_an_unknown_parameter_is_refused_with_a_suggestion_once_every_config_is_declared(ros):
    from rclpy.node import Node

    from smart_ros.params import refuse_unknown_parameters

    @dataclass
    class First:
        rate_limit: float = param(1.0, 'frames a second')

    @dataclass
    class Second:
        burst: float = param(1.0, 'frames at once')

    node = Node('two_configs', context=ros.context, parameter_overrides=[Parameter('rate_limt', value=5.0),
                                                                         Parameter('burst', value=3.0)])
    try:
        declare_config(node, First)  # a value for the second config's parameter is no typo (yet)
        assert declare_config(node, Second).burst == 3.0
        with pytest.raises(ParameterError, match=r'unknown parameter.*rate_limt.*did you mean rate_limit'):
            refuse_unknown_parameters(node)
    finally:
        node.destroy_node()
    node = Node('two_configs', context=ros.context, parameter_overrides=[Parameter('use_sim_time', value=False),
                                                                         Parameter('rate_limit', value=5.0)])
    try:
        assert declare_config(node, First).rate_limit == 5.0
        refuse_unknown_parameters(node)  # ROS's own parameters pass
    finally:
        node.destroy_node()
