"""Refusals of bad values in task-net annotations: the attribute (argument and its type) and the allowed values."""

from __future__ import annotations

import pytest

from smart_control.supervisor.plan_language import DIRECTIONS, PlanError, check_plan


def pnml(places: list[tuple[str, str]], transitions: list[tuple[str, str]], arcs: list[tuple[str, str]]) -> str:
    body = ''.join(f'<place id="{p}"><name><text>{label}</text></name>'
                   + ('<initialMarking><text>1</text></initialMarking>' if k == 0 else '') + '</place>'
                   for k, (p, label) in enumerate(places))
    body += ''.join(f'<transition id="{t}"><name><text>{label}</text></name></transition>' for t, label in transitions)
    body += ''.join(f'<arc id="arc{k}" source="{s}" target="{t}"/>' for k, (s, t) in enumerate(arcs))
    return ('<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
            '<net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet">'
            f'<page id="pg">{body}</page></net></pnml>')


def net(action: str, guard: str = '', decl: str = 'start; roles A, B') -> str:
    return pnml([('i', decl), ('act', action), ('o', 'end')],
                [('t_go', 'go'), ('t_end', f'end {guard}'.strip())],
                [('i', 't_go'), ('t_go', 'act'), ('act', 't_end'), ('t_end', 'o')])


def problems(text: str) -> list[tuple[str, str]]:
    with pytest.raises(PlanError) as err:
        check_plan(text)
    return err.value.problems


def test_a_bad_direction_names_the_argument_and_the_directions():
    [(element, why)] = problems(net('ride(A, sideways, 3)'))
    assert element == 'act'
    assert 'unknown role' not in why
    assert "argument 2 of ride (direction) cannot be 'sideways'" in why
    assert all(d in why for d in DIRECTIONS)


def test_a_word_where_a_number_goes_names_the_argument_and_what_it_takes():
    [(element, why)] = problems(net('wait(1.0)', guard='[done and near(A, B, close)]'))
    assert element == 't_end'
    assert "argument 3 of near (float) cannot be 'close'" in why and 'a number' in why


def test_fired_names_the_transition_names_it_accepts():
    [(element, why)] = problems(net('wait(1.0)', guard='[done and not fired(nowhere, 2)]'))
    assert element == 't_end'
    assert "argument 1 of fired (name) cannot be 'nowhere'" in why
    assert 'end' in why.split('allowed:')[1] and 'go' in why.split('allowed:')[1]


def test_a_number_where_a_direction_goes_lists_the_directions():
    [(element, why)] = problems(net('ride(A, 3, 3)'))
    assert element == 'act' and 'wrong argument types' in why and 'forward, backward, left, right' in why


def test_an_unknown_role_still_says_so_with_the_declared_roles():
    [(element, why)] = problems(net('goto(C, 1.0, 1.0)'))
    assert (element, why) == ('act', "goto(C, 1.0, 1.0): unknown role 'C' (roles: A, B)")


def test_a_bad_outcome_names_the_allowed_outcomes():
    [(element, why)] = problems(net('wait(1.0)', guard='[done] -> MAYBE'))
    assert element == 't_end' and 'DONE or FAILED' in why and 'MAYBE' in why


def test_a_net_whose_soundness_is_not_decided_is_refused_as_not_decided(monkeypatch):
    from smart_control.supervisor import cases
    from smart_petri import dump_pnml
    from smart_petri.examples import parallel_sequences

    engine = cases.check_soundness
    monkeypatch.setattr(cases, 'check_soundness', lambda net: engine(net, time_limit=0.02))
    [(element, why)] = problems(dump_pnml(parallel_sequences(16, 9)))  # ~10^16 markings, 0.02 s
    assert element == '' and why.startswith('soundness not decided') and 'not sound' not in why
    monkeypatch.setattr(cases, 'check_soundness', engine)
    check_plan(dump_pnml(parallel_sequences(16, 9)))  # with the default limit: sound by the rank theorem
