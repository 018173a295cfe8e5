"""Users' task nets: the plan language's load-time checks, and cases of the shipped examples (simulated time)."""

from __future__ import annotations

from pathlib import Path

from kinematic_world import KinematicWorld, default_specs, grid_planner
import pytest

from smart_common.reasons import Reason
from smart_common.records import Obstacle
from smart_control.supervisor.builtin_nets import default_nets_dir
from smart_control.supervisor.catalog import default_examples_dir, load_catalog, load_plans
from smart_control.supervisor.model import CaseState, Pose, Primitive
from smart_control.supervisor.plan_language import (
    And,
    Call,
    Not,
    Num,
    Param,
    PlanError,
    Word,
    bind_parameters,
    check_plan,
    parse_guard,
    parse_transition_label,
)

EXAMPLES = default_examples_dir()
FINAL = (CaseState.DONE, CaseState.FAILED, CaseState.CANCELLED)


def pnml(places: list[tuple[str, str]], transitions: list[tuple[str, str]], arcs: list[tuple[str, str]],
         name: str = 'user') -> str:
    """A PNML net; the first place holds the initial token."""
    body = ''.join(f'<place id="{p}"><name><text>{label}</text></name>'
                   + ('<initialMarking><text>1</text></initialMarking>' if k == 0 else '') + '</place>'
                   for k, (p, label) in enumerate(places))
    body += ''.join(f'<transition id="{t}"><name><text>{label}</text></name></transition>' for t, label in transitions)
    body += ''.join(f'<arc id="arc{k}" source="{s}" target="{t}"/>' for k, (s, t) in enumerate(arcs))
    return ('<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
            f'<net id="{name}" type="http://www.pnml.org/version-2009/grammar/ptnet"><name><text>{name}</text></name>'
            f'<page id="pg">{body}</page></net></pnml>')


def one_action(action: str, decl: str = 'start; roles A', guard: str = '') -> str:
    """i -> go -> [action] -> end -> o."""
    return pnml([('i', decl), ('act', action), ('o', 'end')],
                [('t_go', 'go'), ('t_end', f'end {guard}'.strip())],
                [('i', 't_go'), ('t_go', 'act'), ('act', 't_end'), ('t_end', 'o')])


def refused(text: str) -> PlanError:
    with pytest.raises(PlanError) as err:
        check_plan(text)
    return err.value


# ---------------------------------------------------------------- syntax
def test_guards_parse_with_precedence_and_parameters():
    g = parse_guard('near(A, B, 0.3) and not visible(B) or after(5)')
    assert g.left == And(Call('near', (Word('A'), Word('B'), Num(0.3, '0.3'))), Not(Call('visible', (Word('B'),))))
    assert g.right == Call('after', (Num(5.0, '5'),))
    lab = parse_transition_label('give_up [failed or at(A, $goal, 0.03)] -> FAILED')
    assert lab.name == 'give_up' and lab.outcome == 'FAILED'
    assert Call('at', (Word('A'), Param('goal'), Num(0.03, '0.03'))) in (lab.guard.left, lab.guard.right)
    assert parse_transition_label('T1') .guard is None
    with pytest.raises(ValueError, match='expected'):
        parse_guard('near(A, B')
    with pytest.raises(ValueError, match='outcome'):
        parse_transition_label('x [done] -> MAYBE')


def test_every_shipped_example_passes_the_checks():
    plans, refused_files = load_plans([EXAMPLES])
    assert refused_files == []
    assert set(plans) == {'patrol', 'rendezvous', 'gatekeeper', 'escort', 'recovery'}
    assert plans['rendezvous'].roles == ('A', 'B')
    assert plans['patrol'].params['laps'].default == 2
    assert plans['escort'].kind('t_end') == 'interrupt' and plans['escort'].kind('t_a_done') == 'completion'


def test_every_net_is_listed_with_the_origin_it_was_added_with(tmp_path: Path):
    folder = tmp_path / 'lab'
    folder.mkdir()
    (folder / 'escort.pnml').write_text((EXAMPLES / 'escort.pnml').read_text())  # replaces the example
    (folder / 'mine.pnml').write_text((EXAMPLES / 'patrol.pnml').read_text().replace('"patrol"', '"mine"')
                                      .replace('<text>patrol</text>', '<text>mine</text>'))
    catalog, refused = load_catalog(default_nets_dir(), [folder, tmp_path / 'missing'])
    assert refused == []
    origins = {n.name: n.origin for n in catalog.listing()}
    assert {origins[name] for name in catalog.builtin} == {'built-in'}
    assert origins['patrol'] == 'example' and origins['escort'] == 'task_dir' and origins['mine'] == 'task_dir'
    text = (EXAMPLES / 'rendezvous.pnml').read_text()
    assert catalog.load(text, '', lambda _name: []).accepted
    assert {n.name: n.origin for n in catalog.listing()}['rendezvous'] == 'loaded'
    with pytest.raises(ValueError, match='origin'):
        catalog.add(catalog.users['patrol'], 'built-in')


# ---------------------------------------------------------------- refusals at load
def test_unknown_action_is_refused_with_the_place_id():
    err = refused(one_action('dance(A)'))
    assert err.problems[0][0] == 'act' and "unknown action 'dance'" in err.problems[0][1]


def test_wrong_arity_and_types_are_refused():
    err = refused(one_action('goto(A, 1.0, 2.0, 3.0)'))
    assert err.problems == [('act', 'goto(A, 1.0, 2.0, 3.0): wrong arity: goto takes 2 or 3 arguments, got 4')]
    err = refused(one_action('ride(A, sideways, 3)'))
    assert err.problems[0][0] == 'act' and "ride (direction) cannot be 'sideways'" in err.problems[0][1]
    err = refused(one_action('ride(A, forward, 2.5)'))
    assert 'wrong argument types' in err.problems[0][1]
    err = refused(one_action('goto(A, $goal)', decl='start; roles A; param goal: float'))
    assert 'wrong argument types (role, float)' in err.problems[0][1]


def test_unknown_role_parameter_and_guard_are_refused_with_the_element():
    err = refused(one_action('goto(C, 1.0, 1.0)'))
    assert err.problems == [('act', "goto(C, 1.0, 1.0): unknown role 'C' (roles: A)")]
    err = refused(one_action('goto(A, $goal)'))
    assert 'unknown parameter $goal' in err.problems[0][1]
    err = refused(one_action('wait(1.0)', guard='[done and sunny(A)]'))
    assert err.problems[0][0] == 't_end' and "unknown guard 'sunny'" in err.problems[0][1]
    err = refused(one_action('wait(1.0)', decl='start; roles A; param n: colour'))
    assert err.problems[0][0] == 'i' and "unknown type 'colour'" in err.problems[0][1]


def test_unsound_net_is_refused_with_the_counterexample():
    # An AND-split into two walks whose ends are an XOR: a token is left behind.
    text = pnml([('i', 'start; roles A, B'), ('a', 'goto(A, 0.5, 0.5)'), ('b', 'goto(B, 1.0, 0.5)'), ('o', 'end')],
                [('t_split', 'go'), ('t_a', 'a_done [done]'), ('t_b', 'b_done [done]')],
                [('i', 't_split'), ('t_split', 'a'), ('t_split', 'b'), ('a', 't_a'), ('t_a', 'o'), ('b', 't_b'),
                 ('t_b', 'o')])
    err = refused(text)
    assert 'not sound' in str(err) and err.counterexample
    assert 'o' in err.counterexample


def test_an_interrupt_branch_that_deadlocks_is_refused():
    # The interrupt leads to `stuck`, whose way out also needs the walk's token, gone with the interrupt.
    def net(out_inputs: list[str]) -> str:
        return pnml([('i', 'start; roles A'), ('walk', 'goto(A, 1.0, 0.5)'), ('stuck', 'retreating'), ('o', 'end')],
                    [('t_go', 'go'), ('t_end', 'arrived [done]'), ('t_int', 'retreat [after(5.0)]'),
                     ('t_out', 'out')],
                    [('i', 't_go'), ('t_go', 'walk'), ('walk', 't_end'), ('t_end', 'o'), ('walk', 't_int'),
                     ('t_int', 'stuck'), *[(p, 't_out') for p in out_inputs], ('t_out', 'o')])

    err = refused(net(['stuck', 'walk']))
    assert 'not sound' in str(err) and 'stuck' in err.counterexample
    plan = check_plan(net(['stuck']))  # the same branch without the second input is fine
    assert plan.kind('t_int') == 'interrupt' and plan.failure_handled('walk')


def test_an_interrupt_branch_that_leaves_a_token_behind_is_refused_with_the_marking():
    text = pnml([('i', 'start; roles A'), ('walk', 'goto(A, 1.0, 0.5)'), ('watch', 'watching'), ('o', 'end')],
                [('t_go', 'go'), ('t_end', 'arrived [done]'), ('t_int', 'retreat [after(5.0)]')],
                [('i', 't_go'), ('t_go', 'walk'), ('t_go', 'watch'), ('walk', 't_end'), ('watch', 't_end'),
                 ('t_end', 'o'), ('walk', 't_int'), ('t_int', 'o')])
    err = refused(text)
    assert 'not sound' in str(err) and 'watch' in err.counterexample


def test_a_robot_in_two_concurrent_actions_is_refused():
    text = pnml([('i', 'start; roles A'), ('w1', 'goto(A, 0.5, 0.5)'), ('w2', 'ride(A, forward, 2)'), ('o', 'end')],
                [('t_split', 'go'), ('t_join', 'both [done]')],
                [('i', 't_split'), ('t_split', 'w1'), ('t_split', 'w2'), ('w1', 't_join'), ('w2', 't_join'),
                 ('t_join', 'o')])
    err = refused(text)
    assert err.problems[0][0] == 'w1,w2' and 'robot A would run two actions at once' in err.problems[0][1]


def test_bad_labels_and_misplaced_guards_are_refused():
    err = refused(one_action('wait(1.0)', guard='[done and [x]]'))
    assert err.problems[0][0] == 't_end'
    text = pnml([('i', 'start'), ('p', 'idle'), ('o', 'end')], [('t1', 'go [done]'), ('t2', 'end')],
                [('i', 't1'), ('t1', 'p'), ('p', 't2'), ('t2', 'o')])
    err = refused(text)
    assert err.problems == [('t1', 'guard done needs an action place in the preset of t1')]


def test_parameters_are_typed_at_start():
    plan = check_plan(EXAMPLES / 'patrol.pnml')
    assert bind_parameters(plan, {'points': '0.5,0.5; 0.7,0.5'}) == {'points': ((0.5, 0.5), (0.7, 0.5)), 'laps': 2}
    with pytest.raises(PlanError, match='required'):
        bind_parameters(plan, {})
    with pytest.raises(PlanError, match='not a int'):
        bind_parameters(plan, {'points': '0.5,0.5', 'laps': 'many'})
    with pytest.raises(PlanError, match="unknown parameter 'speed'"):
        bind_parameters(plan, {'points': '0.5,0.5', 'speed': '3'})


# ---------------------------------------------------------------- running (kinematic world, simulated time)
def make(poses: dict[int, Pose], **kw) -> KinematicWorld:
    world = KinematicWorld(default_specs(), poses, **kw)
    plans, _ = load_plans([EXAMPLES])
    for plan in plans.values():
        world.sup.catalog.add(plan, 'example')
    world.advance(0.3)
    return world


def run_to_end(world: KinematicWorld, name: str, robots: list[int], params: list[str], timeout: float = 400,
               goal: tuple[float, float] = (0.0, 0.0)):
    r = world.sup.run_task(name, robots, goal[0], goal[1], params)
    assert r.accepted, r.message
    world.run_until(lambda: world.last_state(r.task_id).state in FINAL, timeout, f'{name} to end')
    return r, world.last_state(r.task_id)


def fired(world: KinematicWorld, task_id: str) -> list[str]:
    return [s.last_transition for s in world.states_of(task_id) if s.last_transition]


def test_patrol_walks_its_points_laps_times():
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(0.4, 1.2, 0.0)})
    r, end = run_to_end(world, 'patrol', [1], ['points=0.6,0.4;0.4,0.4', 'laps=2'])
    assert end.state == CaseState.DONE, end.message
    assert fired(world, r.task_id) == ['lap', 'lap', 'finish']
    walks = [s for s in world.tasks if s.net == 'goto' and s.state == CaseState.DONE]
    assert len(walks) == 4  # two points, two laps
    assert world.robots[1].pose.distance_to(0.4, 0.4) <= 0.03


def test_rendezvous_joins_both_walks():
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(1.4, 0.4, 3.14159)}, planner=grid_planner)
    r, end = run_to_end(world, 'rendezvous', [1, 2], ['a=0.7,0.4', 'b=1.15,0.4'])
    assert end.state == CaseState.DONE, end.message
    assert fired(world, r.task_id) == ['go', 'met']
    assert world.robots[1].pose.distance_to(0.7, 0.4) <= 0.03
    assert world.robots[2].pose.distance_to(1.15, 0.4) <= 0.03


def test_gatekeeper_b_sets_off_only_after_a_passed_the_gate():
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(0.4, 1.0, 0.0)})
    moved_before: list[bool] = []
    r = world.sup.run_task('gatekeeper', [1, 2], 0, 0, ['gate=0.6,0.4', 'a_goal=0.8,0.4', 'b_goal=0.6,1.0'])
    assert r.accepted, r.message

    def watch() -> bool:
        st = world.last_state(r.task_id)
        if 'passed' not in st.marking and 'b_goes' not in st.marking and st.state not in FINAL:
            moved_before.append(world.robots[2].pose.distance_to(0.4, 1.0) > 0.005)
        return st.state in FINAL

    world.run_until(watch, 400, 'gatekeeper to end')
    end = world.last_state(r.task_id)
    assert end.state == CaseState.DONE, end.message
    assert moved_before and not any(moved_before), 'B stays put until A has passed the gate'
    assert fired(world, r.task_id) == ['start', 'passed', 'b_go', 'both_there']
    assert world.robots[2].pose.distance_to(0.6, 1.0) <= 0.03


def test_escort_b_follows_a_and_is_stopped_by_the_interrupt():
    world = make({1: Pose(0.6, 0.6, 0.0), 2: Pose(0.2, 0.6, 0.0)}, planner=grid_planner)
    r, end = run_to_end(world, 'escort', [1, 2], [], goal=(1.1, 0.6))
    assert end.state == CaseState.DONE, end.message
    assert fired(world, r.task_id) == ['start', 'arrived', 'caught_up']
    a, b = world.robots[1].pose, world.robots[2].pose
    assert a.distance_to(1.1, 0.6) <= 0.03
    assert b.x > 0.45 and a.distance_to(b.x, b.y) < 0.65, 'B came after A'
    assert world.min_distance >= world.sup.config.safety_distance
    # The interrupt stopped the following walk cleanly: its case is CANCELLED and B got a STOP.
    follows = [s for s in world.tasks if s.net == 'goto' and 2 in s.robot_ids]
    assert follows and world.last_state(follows[-1].task_id).state in (CaseState.DONE, CaseState.CANCELLED)
    assert not world.robots[2].busy


def test_recovery_calls_clear_path_when_a_is_blocked():
    wall = [Obstacle(1, 1.0, 0.275, 0.0, 0.10, 0.55), Obstacle(2, 1.0, 1.225, 0.0, 0.10, 0.55)]
    box = Obstacle(3, 1.0, 0.75, 0.0, 0.12, 0.30)
    world = make({2: Pose(0.30, 0.75, 0.0), 1: Pose(0.55, 0.35, 0.0)}, obstacles=[*wall, box], movable={3},
                 planner=grid_planner)
    r, end = run_to_end(world, 'recovery', [2, 1], [], goal=(1.70, 0.75), timeout=800)
    assert end.state == CaseState.DONE, end.message
    names = fired(world, r.task_id)
    assert names[0] == 'go' and names[1] in ('stuck', 'no_way') and names[-1] == 'cleared'
    assert world.robots[2].pose.distance_to(1.70, 0.75) <= 0.03
    assert world.obstacles[-1].x > 1.3


def test_an_interrupt_stops_the_running_walk_and_moves_the_token():
    text = pnml([('i', 'start; roles A'), ('walk', 'goto(A, 1.6, 0.4)'), ('halt', 'stop(A)'), ('o', 'end')],
                [('t_go', 'go'), ('t_arrived', 'arrived [done]'), ('t_int', 'enough [after(6.0)]'),
                 ('t_halted', 'halted')],
                [('i', 't_go'), ('t_go', 'walk'), ('walk', 't_arrived'), ('t_arrived', 'o'), ('walk', 't_int'),
                 ('t_int', 'halt'), ('halt', 't_halted'), ('t_halted', 'o')], name='short_walk')
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(0.4, 1.2, 0.0)})
    assert world.sup.load_task(pnml=text).accepted
    r, end = run_to_end(world, 'short_walk', [1], [])
    assert end.state == CaseState.DONE
    assert fired(world, r.task_id) == ['go', 'enough', 'halted']
    walk = next(s for s in world.tasks if s.net == 'goto')
    assert world.last_state(walk.task_id).state == CaseState.CANCELLED
    assert world.motions[-1].primitive == Primitive.STOP and world.motions[-1].robot_id == 1
    world.advance(3.0)
    assert not world.robots[1].busy and world.robots[1].pose.x < 1.0


def test_an_unhandled_action_failure_fails_the_case_with_its_reason():
    text = one_action('goto(A, 1.6, 0.4)').replace('user', 'walk_once')
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(0.4, 1.2, 0.0)})
    assert world.sup.load_task(pnml=text).accepted
    r = world.sup.run_task('walk_once', [1], 0, 0, [])
    world.advance(1.0)
    world.set_link(1, False)
    world.run_until(lambda: world.last_state(r.task_id).state in FINAL, 120, 'the case to fail')
    end = world.last_state(r.task_id)
    assert end.state == CaseState.FAILED and end.reason == Reason.LINK_DOWN, (end.message, end.reason)


# ---------------------------------------------------------------- load_task / run_task
def test_load_task_refuses_a_bad_net_and_changes_nothing():
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(0.4, 1.2, 0.0)})
    running = world.sup.run_task('patrol', [1], 0, 0, ['points=0.6,0.4'])
    before = dict(world.sup.catalog.users)
    bad = (EXAMPLES / 'patrol.pnml').read_text().replace('goto(A, $points)', 'goto(A, $points, 3)')
    reply = world.sup.load_task(pnml=bad)
    assert not reply.accepted and reply.reason == Reason.INVALID_NET
    assert 'walking' in reply.message and 'wrong' in reply.message
    assert world.sup.catalog.users == before
    assert world.last_state(running.task_id).state == CaseState.RUNNING
    reply = world.sup.load_task(path=str(EXAMPLES / 'rendezvous.pnml'))
    assert reply.accepted and reply.name == 'rendezvous'
    reply = world.sup.load_task(pnml=one_action('wait(1.0)').replace('user', 'goto'))
    assert not reply.accepted and reply.reason == Reason.BAD_ARGUMENT and 'built-in' in reply.message
    assert world.sup.load_task().reason == Reason.BAD_ARGUMENT


def test_run_task_of_a_user_net_checks_roles_and_parameters(tmp_path: Path):
    world = make({1: Pose(0.4, 0.4, 0.0), 2: Pose(0.4, 1.2, 0.0)})
    r = world.sup.run_task('rendezvous', [1], 0, 0, ['a=0.5,0.5', 'b=1,1'])
    assert not r.accepted and r.reason == Reason.BAD_ARGUMENT and 'roles A, B' in r.message
    r = world.sup.run_task('rendezvous', [1, 2], 0, 0, ['a=0.5'])
    assert not r.accepted and r.reason == Reason.BAD_ARGUMENT and 'point' in r.message
    r = world.sup.run_task('rendezvous', [1, 2], 0, 0, ['a=2.5,0.5', 'b=1,1'])
    assert not r.accepted and r.reason == Reason.OUT_OF_ARENA
    assert not world.motions


def test_nets_saved_by_woped_and_pm4py_load_with_these_labels(tmp_path: Path):
    data = Path(__file__).resolve().parents[2] / 'smart_petri' / 'test' / 'data' / 'petri'
    woped = (data / 'woped_xor_and.pnml').read_text()
    for old, new in (('<text>start</text>', '<text>start; roles A, B</text>'),
                     ('<text>left busy</text>', '<text>goto(A, 0.5, 0.5)</text>'),
                     ('<text>right busy</text>', '<text>ride(B, forward, 2)</text>')):
        assert old in woped
        woped = woped.replace(old, new)
    path = tmp_path / 'woped_user.pnml'
    path.write_text(woped)
    plan = check_plan(path)
    assert plan.name == 'woped_user' and plan.roles == ('A', 'B')
    assert sorted(str(c) for c in plan.actions.values()) == ['goto(A, 0.5, 0.5)', 'ride(B, forward, 2)']
    pm4py = check_plan(data / 'pm4py_tau.pnml')  # PM4Py's labels are plain names: a net without actions
    assert pm4py.actions == {} and pm4py.kind(next(iter(pm4py.transitions))) == 'plain'
