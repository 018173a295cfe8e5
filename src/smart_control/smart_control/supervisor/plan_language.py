"""The plan language of task nets: labels on PNML places and transitions, checked at load (no ROS).

A task net is a PNML WF-net whose labels (the ``<name>`` of places and
transitions, what WoPeD and PM4Py edit) form a small plan language, close to
Petri Net Plans (PNP)::

    source place    start; roles A, B; param goal: point; param laps: int = 2
    action place    goto(A, $goal)          goto(A, 1.20, 0.40)     wait(2.0)
    transition      lap [done and not fired(lap, $laps)]
                    retreat [near(A, B, 0.3)]          (an interrupt: ends the running action)
                    give_up [failed] -> FAILED

The grammar, the action and guard library and their semantics are in
docs/task_nets.md. :func:`check_plan` loads and checks a net: a WF-net,
sound (the engine's counterexample otherwise), every label parses, every
action, guard, role and parameter is known with the right arity and types,
and no robot is used by two action places marked at once. Every problem
names the element id and the reason.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
import math
from pathlib import Path
import re

from smart_petri import Marking, PetriError, PetriNet, check_workflow, load_pnml

from .cases import check_sound

# ---------------------------------------------------------------- vocabulary
#: Parameter types a net may declare, and the literal types action/guard arguments take.
PARAM_TYPES = ('float', 'int', 'point', 'points', 'obstacle', 'direction')
DIRECTIONS = ('forward', 'backward', 'left', 'right')

#: Actions (on places): name → accepted argument type lists ('role' = a declared role, 'name' = a word).
#: The first block is what users write; the second is the library the built-in nets (goto, free_ride,
#: collision, clear_path) are made of, open to users' nets too (docs/task_nets.md).
ACTIONS: dict[str, tuple[tuple[str, ...], ...]] = {
    'goto': (('role', 'point'), ('role', 'float', 'float'), ('role', 'points')),
    'ride': (('role', 'direction', 'int'),),
    'stop': (('role',),),
    'wait': (('float',),),
    'follow': (('role', 'role', 'float'),),
    'clear_path': (('role', 'role', 'point'), ('role', 'role', 'float', 'float')),
    # the walking loop of goto
    'plan': (('role', 'point'), ('role', 'float', 'float')),
    'decide': (('role',),),
    'step': (('role',),),
    'retry_wait': (('role',),),
    'pause': (('role',),),
    'give_way': (('role',),),
    # free_ride
    'play': (('role', 'direction', 'int'),),
    # collision
    'hold': (('role',),),
    'stand': (('role',),),
    'release': (('role', 'role'),),
    # clear_path
    'survey': (('role', 'role', 'point'), ('role', 'role', 'float', 'float')),
    'stage': (('role',),),
    'push': (('role',),),
    'retreat': (('role',),),
}

#: Actions that drive only some of their robots (argument positions); the others are only watched.
DRIVES: dict[str, tuple[int, ...]] = {'follow': (0,), 'release': (0,), 'survey': ()}

#: Guards (conditions on transitions): name → accepted argument type lists.
GUARDS: dict[str, tuple[tuple[str, ...], ...]] = {
    'near': (('role', 'role', 'float'),),
    'far': (('role', 'role', 'float'),),
    'visible': (('role',),),
    'at': (('role', 'point', 'float'), ('role', 'float', 'float', 'float')),
    'blocked': (('role',), ('role', 'float')),
    'link_up': (('role',),),
    'after': (('float',),),
    'fired': (('name', 'int'),),
    'done': ((),),
    'failed': ((),),
    # the library of the built-in nets
    'safe': (('role',),),
    'held': (('role',),),
    'arrived': (('role',),),
    'may_retry': (('role',),),
    'replan_due': (('role',),),
    'pushes_left': ((),),
    # example1 (the live system model): events, each consumed by the transition that fires on it
    'frame': ((),),
    'plan_requested': ((),),
    'plan_answered': ((),),
    'motion': ((),),
    'stopping': ((),),
}

#: Guards that are events: a transition that fires with one of them (not under ``not``) consumes it.
EVENT_GUARDS = frozenset({'frame', 'plan_requested', 'plan_answered', 'motion'})

#: Guards that speak about the transition's input actions (make it a completion transition).
COMPLETION_GUARDS = frozenset({'done', 'failed'})


class PlanError(Exception):
    """A task net refused at load, or parameters refused at start: ``problems`` lists (element, reason)."""

    def __init__(self, problems: list[tuple[str, str]], counterexample: str = '', unreadable: bool = False) -> None:
        self.problems = list(problems)
        self.counterexample = counterexample
        self.unreadable = unreadable  # the file could not be read or parsed as PNML (not a verdict on a net)
        super().__init__('; '.join(f'{el}: {why}' if el else why for el, why in self.problems))


# ---------------------------------------------------------------- syntax tree
@dataclass(frozen=True)
class Num:
    value: float
    text: str


@dataclass(frozen=True)
class Word:
    name: str


@dataclass(frozen=True)
class Param:
    name: str


Arg = Num | Word | Param


@dataclass(frozen=True)
class Call:
    """``name(arg, ...)``: an action on a place, or a guard atom."""

    name: str
    args: tuple[Arg, ...] = ()

    def __str__(self) -> str:
        return f'{self.name}({", ".join(_arg_text(a) for a in self.args)})'


@dataclass(frozen=True)
class Not:
    operand: Expr


@dataclass(frozen=True)
class And:
    left: Expr
    right: Expr


@dataclass(frozen=True)
class Or:
    left: Expr
    right: Expr


Expr = Call | Not | And | Or


def _arg_text(a: Arg) -> str:
    return a.text if isinstance(a, Num) else f'${a.name}' if isinstance(a, Param) else a.name


def atoms(e: Expr) -> Iterator[Call]:
    """Every guard atom of ``e``."""
    if isinstance(e, Call):
        yield e
    elif isinstance(e, Not):
        yield from atoms(e.operand)
    else:
        yield from atoms(e.left)
        yield from atoms(e.right)


def positive_atoms(e: Expr) -> Iterator[Call]:
    """The atoms of ``e`` not under a ``not`` (the events a firing consumes)."""
    if isinstance(e, Call):
        yield e
    elif isinstance(e, (And, Or)):
        yield from positive_atoms(e.left)
        yield from positive_atoms(e.right)


_TOKEN = re.compile(r'\s*(?:(?P<num>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<param>\$[A-Za-z_]\w*)|'
                    r'(?P<word>[A-Za-z_]\w*)|(?P<op>[(),]))')


def _tokens(text: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise ValueError(f'unexpected {text[pos:].strip()[:12]!r} at column {pos + 1}')
        kind = m.lastgroup
        out.append((kind, m.group(kind)))
        pos = m.end()
    return out


class _Parser:
    def __init__(self, text: str) -> None:
        self.toks = _tokens(text)
        self.k = 0

    def peek(self) -> tuple[str, str] | None:
        return self.toks[self.k] if self.k < len(self.toks) else None

    def take(self, value: str | None = None) -> tuple[str, str]:
        t = self.peek()
        if t is None:
            raise ValueError(f'expected {value or "more"} at the end')
        if value is not None and t[1] != value:
            raise ValueError(f'expected {value!r}, found {t[1]!r}')
        self.k += 1
        return t

    def end(self) -> None:
        if self.peek() is not None:
            raise ValueError(f'unexpected {self.peek()[1]!r}')

    def expr(self) -> Expr:
        left = self.conj()
        while self.peek() == ('word', 'or'):
            self.take()
            left = Or(left, self.conj())
        return left

    def conj(self) -> Expr:
        left = self.unary()
        while self.peek() == ('word', 'and'):
            self.take()
            left = And(left, self.unary())
        return left

    def unary(self) -> Expr:
        t = self.peek()
        if t == ('word', 'not'):
            self.take()
            return Not(self.unary())
        if t == ('op', '('):
            self.take()
            e = self.expr()
            self.take(')')
            return e
        return self.call()

    def call(self) -> Call:
        kind, name = self.take()
        if kind != 'word' or name in ('and', 'or', 'not'):
            raise ValueError(f'expected a name, found {name!r}')
        args: list[Arg] = []
        if self.peek() == ('op', '('):
            self.take()
            if self.peek() != ('op', ')'):
                while True:
                    args.append(self.arg())
                    if self.peek() == ('op', ','):
                        self.take()
                        continue
                    break
            self.take(')')
        return Call(name, tuple(args))

    def arg(self) -> Arg:
        kind, text = self.take()
        if kind == 'num':
            return Num(float(text), text)
        if kind == 'param':
            return Param(text[1:])
        if kind == 'word':
            return Word(text)
        raise ValueError(f'expected an argument, found {text!r}')


def parse_call(text: str) -> Call:
    """Parse an action label ``name(arg, ...)`` (raises ValueError with the reason)."""
    p = _Parser(text)
    c = p.call()
    p.end()
    return c


def parse_guard(text: str) -> Expr:
    """Parse a guard ``atom``, ``not g``, ``g and g``, ``g or g``, ``(g)`` (raises ValueError)."""
    p = _Parser(text)
    e = p.expr()
    p.end()
    return e


@dataclass(frozen=True)
class TransitionLabel:
    """A parsed transition label: ``name [guard] -> OUTCOME`` (each part optional)."""

    name: str
    guard: Expr | None = None
    outcome: str = ''  # 'DONE', 'FAILED' or '' (DONE, FAILED when the guard says `failed`)


_TRANSITION = re.compile(r'^(?P<name>[^\[\]]*?)\s*(?:\[(?P<guard>[^\[\]]*)\])?\s*(?:->\s*(?P<out>\w+))?\s*$')


def parse_transition_label(text: str) -> TransitionLabel:
    m = _TRANSITION.match(text or '')
    if m is None:
        raise ValueError('a transition label is "name [guard] -> DONE|FAILED" (brackets unbalanced?)')
    out = (m.group('out') or '').upper()
    if out not in ('', 'DONE', 'FAILED'):
        raise ValueError(f'outcome must be DONE or FAILED, not {m.group("out")!r}')
    guard = m.group('guard')
    if guard is not None and not guard.strip():
        raise ValueError('empty guard []')
    return TransitionLabel(m.group('name').strip(), parse_guard(guard) if guard is not None else None, out)


def transition_label_text(t) -> str:
    """A transition's label: its name, then the guard of a ``<toolspecific tool="smart_control">``
    ``<guard>...</guard>`` element if it has one (for nets whose transition names are fixed, e.g. the
    paper's T1-T8 of example1)."""
    text = t.name or ''
    for x in getattr(t, 'extras', ()):
        if getattr(x, 'tag', '') == 'toolspecific' and x.attrib.get('tool') == 'smart_control':
            g = x.child('guard')
            if g is not None and g.text().strip():
                text = f'{text} [{g.text().strip()}]'
    return text


_CALL_SHAPE = re.compile(r'^\s*[A-Za-z_]\w*\(.*\)\s*$')  # `name(`: an action; `text (note)`: a plain place


# ---------------------------------------------------------------- the checked net
@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: str
    default: object = None  # a parsed value, or None = required


@dataclass
class PlanNet:
    """A task net that passed :func:`check_plan`: the engine's net plus its parsed labels."""

    name: str
    net: PetriNet
    source: str
    sink: str
    roles: tuple[str, ...]
    params: dict[str, ParamSpec]
    actions: dict[str, Call]  # action place id → action
    transitions: dict[str, TransitionLabel]  # transition id → label
    path: str = ''
    description: str = ''
    summary: str = field(default='')
    pnml: str = field(default='', repr=False)  # the document as it was checked
    _kinds: dict[str, str] = field(default_factory=dict, init=False, repr=False, compare=False)

    def name_of(self, tid: str) -> str:
        """The transition's name part (its id when the label has none)."""
        return self.transitions[tid].name or tid

    def kind(self, tid: str) -> str:
        """'completion' (guard says done/failed, or none from an action place), 'interrupt' or 'plain'.

        Kept per transition (a case asks on every step; the net does not change once checked).
        """
        kind = self._kinds.get(tid)
        if kind is None:
            kind = self._kinds[tid] = self._kind(tid)
        return kind

    def _kind(self, tid: str) -> str:
        label = self.transitions[tid]
        has_action_input = any(p in self.actions for p in self.net.preset(tid))
        if label.guard is not None and any(a.name in COMPLETION_GUARDS for a in atoms(label.guard)):
            return 'completion'
        if not has_action_input:
            return 'plain'
        return 'interrupt' if label.guard is not None else 'completion'

    def outcome(self, tid: str) -> str:
        label = self.transitions[tid]
        if label.outcome:
            return label.outcome
        if label.guard is not None and any(a.name == 'failed' for a in atoms(label.guard)):
            return 'FAILED'
        return 'DONE'

    def failure_handled(self, place: str) -> bool:
        """Some transition out of the action place takes its failure (guard with ``failed``, or an interrupt)."""
        for tid in self.net.postset(place):
            g = self.transitions[tid].guard
            if g is not None and (self.kind(tid) == 'interrupt' or any(a.name == 'failed' for a in atoms(g))):
                return True
        return False


def _parse_value(type_: str, text: str) -> object:
    """A parameter value given as text (``"0.5,0.4"`` for a point, ``"x,y;x,y"`` for points)."""
    t = text.strip()
    try:
        if type_ == 'float':
            v = float(t)
            if not math.isfinite(v):
                raise ValueError
            return v
        if type_ in ('int', 'obstacle'):
            return int(t)
        if type_ == 'point':
            x, y = (float(s) for s in t.replace(' ', '').split(','))
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError
            return (x, y)
        if type_ == 'points':
            pts = [_parse_value('point', s) for s in t.split(';') if s.strip()]
            if not pts:
                raise ValueError
            return tuple(pts)
        if type_ == 'direction':
            if t not in DIRECTIONS:
                raise ValueError
            return t
    except ValueError:
        pass
    hint = {'point': '"x,y"', 'points': '"x,y;x,y;..."', 'direction': ' or '.join(DIRECTIONS)}.get(type_, '')
    raise ValueError(f'{text!r} is not a {type_}{" (" + hint + ")" if hint else ""}')


def _declarations(label: str, element: str, problems: list[tuple[str, str]]
                  ) -> tuple[tuple[str, ...], dict[str, ParamSpec]]:
    roles: list[str] = []
    params: dict[str, ParamSpec] = {}
    for k, part in enumerate(s.strip() for s in label.split(';')):
        if not part:
            continue
        word = part.split(None, 1)[0]
        if word == 'roles':
            for r in part[len('roles'):].split(','):
                r = r.strip()
                if not re.fullmatch(r'[A-Za-z_]\w*', r):
                    problems.append((element, f'bad role name {r!r} in "{part}"'))
                elif r in roles:
                    problems.append((element, f'role {r} declared twice'))
                else:
                    roles.append(r)
        elif word == 'param':
            m = re.fullmatch(r'param\s+([A-Za-z_]\w*)\s*:\s*(\w+)\s*(?:=\s*(.+))?', part)
            if m is None:
                problems.append((element, f'bad parameter declaration "{part}" (param NAME: TYPE [= DEFAULT])'))
                continue
            name, type_, default = m.groups()
            if type_ not in PARAM_TYPES:
                problems.append((element, f'parameter {name}: unknown type {type_!r} '
                                          f'(types: {", ".join(PARAM_TYPES)})'))
                continue
            value = None
            if default is not None:
                try:
                    value = _parse_value(type_, default)
                except ValueError as err:
                    problems.append((element, f'parameter {name}: default {err}'))
                    continue
            params[name] = ParamSpec(name, type_, value)
        elif k > 0:
            problems.append((element, f'"{part}" is not a declaration (roles A, B; param NAME: TYPE [= DEFAULT])'))
    return tuple(roles), params


def _arg_type(a: Arg, roles: tuple[str, ...], params: Mapping[str, ParamSpec]) -> str | None:
    if isinstance(a, Num):
        return 'int' if a.value.is_integer() and '.' not in a.text and 'e' not in a.text.lower() else 'float'
    if isinstance(a, Param):
        spec = params.get(a.name)
        return spec.type if spec else None
    if a.name in roles:
        return 'role'
    return 'direction' if a.name in DIRECTIONS else 'name'


def _fits(want: str, got: str) -> bool:
    return want == got or (want == 'float' and got == 'int') or (want == 'name' and got in ('name', 'direction'))


#: What an argument of each type may be, for refusals (docs/task_nets.md).
_ALLOWED = {'float': 'a number', 'int': 'a whole number', 'point': 'a $parameter of type point',
            'points': 'a $parameter of type points', 'obstacle': 'a whole number (an obstacle id)'}


def _allowed(want: str, roles: tuple[str, ...], transition_names: set[str]) -> str:
    if want == 'direction':
        return ', '.join(DIRECTIONS)
    if want == 'role':
        return f'a declared role: {", ".join(roles) or "none declared"}'
    if want == 'name':
        return f'a transition name of the net: {", ".join(sorted(transition_names)) or "none"}'
    return _ALLOWED.get(want, want)


def _bad_word(call: Call, k: int, sigs: tuple[tuple[str, ...], ...], roles: tuple[str, ...],
              transition_names: set[str]) -> str:
    """Why the word at argument k is refused: the attribute (argument, its type) and the values it allows."""
    word = call.args[k].name
    wants = sorted({sig[k] for sig in sigs if len(sig) == len(call.args)})
    if not wants or wants == ['role']:
        return f'{call}: unknown role {word!r} (roles: {", ".join(roles) or "none declared"})'
    allowed = '; '.join(f'{w}: {_allowed(w, roles, transition_names)}' for w in wants)
    return f'{call}: argument {k + 1} of {call.name} ({" or ".join(wants)}) cannot be {word!r} (allowed: {allowed})'


def check_call(call: Call, table: Mapping[str, tuple[tuple[str, ...], ...]], what: str, roles: tuple[str, ...],
               params: Mapping[str, ParamSpec], transition_names: set[str]) -> list[str]:
    """Why ``call`` is not a valid action/guard of ``table`` (empty list = valid)."""
    sigs = table.get(call.name)
    if sigs is None:
        return [f'unknown {what} {call.name!r} (known: {", ".join(sorted(table))})']
    problems = []
    for k, a in enumerate(call.args):
        if isinstance(a, Param) and a.name not in params:
            problems.append(f'{call}: unknown parameter ${a.name} (declared: '
                            f'{", ".join("$" + p for p in params) or "none"})')
        if isinstance(a, Word) and a.name not in roles and a.name not in DIRECTIONS and not (
                call.name == 'fired' and a.name in transition_names):
            problems.append(_bad_word(call, k, sigs, roles, transition_names))
    if problems:
        return problems
    arity = sorted({len(s) for s in sigs})
    if len(call.args) not in arity:
        return [f'{call}: wrong arity: {call.name} takes {" or ".join(map(str, arity))} arguments, '
                f'got {len(call.args)}']
    got = [_arg_type(a, roles, params) for a in call.args]
    for sig in sigs:
        if len(sig) == len(got) and all(_fits(w, g) for w, g in zip(sig, got, strict=True)):
            return []
    want = ' | '.join(f'{call.name}({", ".join(s)})' for s in sigs if len(s) == len(got))
    hint = '' if 'direction' not in want else f' (direction: {", ".join(DIRECTIONS)})'
    return [f'{call}: wrong argument types ({", ".join(map(str, got))}); expected {want}{hint}']


def robots_of(call: Call, roles: tuple[str, ...]) -> list[str]:
    """The roles an action drives (a robot does one thing at a time; ``follow`` only watches its leader)."""
    keep = DRIVES.get(call.name)
    return [a.name for k, a in enumerate(call.args)
            if isinstance(a, Word) and a.name in roles and (keep is None or k in keep)]


def _concurrency(plan: PlanNet, max_markings: int = 20000) -> list[tuple[str, str]]:
    """Reachable markings in which one role is used by two marked action places (or one place twice)."""
    net = plan.net
    start = Marking({plan.source: 1})
    seen = {start: ()}
    queue = deque([start])
    while queue and len(seen) <= max_markings:
        m = queue.popleft()
        users: dict[str, list[str]] = {}
        for place, n in m.items():
            call = plan.actions.get(place)
            if call is None:
                continue
            for role in robots_of(call, plan.roles):
                users.setdefault(role, []).extend([place] * n)
        for role, places in users.items():
            if len(places) > 1:
                trace = ', '.join(seen[m]) or '(start)'
                return [(','.join(sorted(set(places))),
                         f'robot {role} would run two actions at once: '
                         f'{" and ".join(f"{p} {plan.actions[p]}" for p in places)} are marked together in {m} '
                         f'(after {trace}); a robot does one thing at a time')]
        for tid in net.enabled_transitions(m):
            nxt = net.fire(m, tid)
            if nxt not in seen:
                seen[nxt] = (*seen[m], tid)
                queue.append(nxt)
    return []


def check_plan(source: str | Path | bytes, name: str | None = None) -> PlanNet:
    """Load a PNML task net (path or text) and check it; raise :class:`PlanError` naming every problem."""
    origin = str(source) if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip()
                                                           .startswith('<')) else ''
    try:
        net = load_pnml(source)
    except (OSError, PetriError) as err:
        raise PlanError([(getattr(err, 'element', '') or '', f'cannot load the net: {err}')],
                        unreadable=True) from err
    wf = check_workflow(net)
    if not wf.is_wf_net:
        raise PlanError([('', f'not a WF-net: {p}') for p in wf.problems])
    problems: list[tuple[str, str]] = []
    src_place = net.places[wf.source]
    roles, params = _declarations(src_place.name or '', wf.source, problems)
    tlabels: dict[str, TransitionLabel] = {}
    for tid, t in net.transitions.items():
        try:
            tlabels[tid] = parse_transition_label(transition_label_text(t))
        except ValueError as err:
            problems.append((tid, f'label "{transition_label_text(t)}": {err}'))
    tnames = {lab.name for lab in tlabels.values() if lab.name}
    actions: dict[str, Call] = {}
    action_shaped: set[str] = set()  # places labelled as actions, valid or not
    for pid, p in net.places.items():
        label = (p.name or '').strip()
        if pid == wf.source or not _CALL_SHAPE.match(label):
            continue  # a plain place (any description)
        action_shaped.add(pid)
        if pid == wf.sink:
            problems.append((pid, f'the sink place cannot run an action ("{label}")'))
            continue
        try:
            call = parse_call(label)
        except ValueError as err:
            problems.append((pid, f'action "{label}": {err}'))
            continue
        why = check_call(call, ACTIONS, 'action', roles, params, tnames)
        problems.extend((pid, w) for w in why)
        if not why:
            actions[pid] = call
    for tid, lab in tlabels.items():
        if lab.guard is None:
            continue
        action_inputs = [p for p in net.preset(tid) if p in action_shaped]
        for atom in atoms(lab.guard):
            problems.extend((tid, w) for w in check_call(atom, GUARDS, 'guard', roles, params, tnames))
            if atom.name in COMPLETION_GUARDS and not action_inputs:
                problems.append((tid, f'guard {atom.name} needs an action place in the preset of {tid}'))
    if problems:
        raise PlanError(problems)
    ok, why = check_sound(net)
    if not ok:
        verdict = '' if why.startswith('soundness not decided') else 'the net is not sound: '
        raise PlanError([('', f'{verdict}{why}')], counterexample=why)
    plan = PlanNet(name or net.name or (Path(origin).stem if origin else net.id), net, wf.source, wf.sink, roles,
                   params, actions, tlabels, origin)
    plan.pnml = source.decode('utf-8', 'replace') if isinstance(source, bytes) else \
        Path(source).read_text(encoding='utf-8', errors='replace') if origin else str(source)
    conflicts = _concurrency(plan)
    if conflicts:
        raise PlanError(conflicts)
    plan.summary = (f'task net {plan.name}: sound WF-net, {len(net.places)} places, {len(net.transitions)} '
                    f'transitions, {len(actions)} actions; roles {", ".join(roles) or "none"}; parameters '
                    f'{", ".join(f"${p.name}: {p.type}" for p in params.values()) or "none"}')
    return plan


def bind_parameters(plan: PlanNet, given: Mapping[str, str]) -> dict[str, object]:
    """Parse the ``name=value`` texts given at start against the net's declarations (raise PlanError)."""
    problems, values = [], {}
    for key, text in given.items():
        spec = plan.params.get(key)
        if spec is None:
            problems.append(('', f'unknown parameter {key!r} (declared: {", ".join(plan.params) or "none"})'))
            continue
        try:
            values[key] = _parse_value(spec.type, text)
        except ValueError as err:
            problems.append(('', f'parameter {key}: {err}'))
    for spec in plan.params.values():
        if spec.name not in values and spec.name not in given:
            if spec.default is None:
                problems.append(('', f'parameter {spec.name} ({spec.type}) is required'))
            else:
                values[spec.name] = spec.default
    if problems:
        raise PlanError(problems)
    return values


def parse_assignments(items: list[str]) -> dict[str, str]:
    """``["goal=0.5,0.4", ...]`` → ``{"goal": "0.5,0.4"}`` (raises PlanError on an item without ``=``)."""
    out = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise PlanError([('', f'parameter {item!r} is not name=value')])
        out[key.strip()] = value.strip()
    return out
