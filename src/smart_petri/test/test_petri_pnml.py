"""PNML: the forms WoPeD, PM4Py and the standard write; round trips; refused documents."""

from __future__ import annotations

from pathlib import Path

import pytest

from smart_petri import Marking, PetriNet, PnmlError, check_soundness, dump_pnml, load_pnml, save_pnml
from smart_petri.examples import parallel_sequences

DATA = Path(__file__).parent / 'data' / 'petri'
NS = 'http://www.pnml.org/version-2009/grammar/pnml'
PT = 'http://www.pnml.org/version-2009/grammar/ptnet'


def structure(net: PetriNet) -> tuple:
    """Everything that defines the net's behaviour and labels.

    Nodes without a page are written on the default page ``page0``: the two count as the same.
    """
    def page(p: str | None) -> str:
        return p or 'page0'

    return (
        net.id, net.name,
        sorted((p.id, p.name, p.initial, page(p.page)) for p in net.places.values()),
        sorted((t.id, t.name, page(t.page)) for t in net.transitions.values()),
        sorted((a.id, a.source, a.target, a.weight, page(a.page)) for a in net.arcs.values()),
        sorted((g.id, g.name, g.parent) for g in net.pages.values() if g.id != 'page0'),
        [dict(m) for m in net.final_markings],
    )


def test_iso_file_with_pages_reference_and_weights():
    net = load_pnml(DATA / 'iso_pages_weighted.pnml')
    assert net.id == 'weighted' and net.name == 'Weighted hand-over'
    assert set(net.pages) == {'top', 'sub'} and net.pages['sub'].parent == 'top'
    assert net.places['half'].page == 'sub' and net.places['i'].page == 'top'
    assert net.places['parts'].name == 'parts ready'
    # the referencePlace is resolved to the place it names
    assert net.arc('parts', 't_use').weight == 2
    assert net.arc('parts', 't_last').weight == 1
    assert net.arc('t_split', 'parts').weight == 3
    assert 'parts_ref' not in net.places
    assert net.initial_marking() == Marking()  # the file gives no initial marking
    assert check_soundness(net).sound


def test_woped_file():
    net = load_pnml(DATA / 'woped_xor_and.pnml')
    assert net.id == 'noID' and net.pages == {}
    assert net.initial_marking() == Marking(p1=1)
    assert net.places['p1'].name == 'start'
    # WoPeD's XOR operator is two transitions with one name
    assert [t.id for t in net.transitions_named('left or skip')] == ['t3_op_1', 't3_op_2']
    tool = [x for x in net.transitions['t1'].extras if x.tag == 'toolspecific']
    assert tool and tool[0].attrib['tool'] == 'WoPeD' and tool[0].child('trigger').attrib['type'] == '200'
    assert any(x.tag == 'toolspecific' for x in net.extras)  # the net-level WoPeD block
    assert check_soundness(net).sound


def test_woped_namespace_is_read_like_none():
    text = (DATA / 'woped_xor_and.pnml').read_text().replace('<pnml>', '<pnml xmlns="pnml.woped.org">')
    assert structure(load_pnml(text)) == structure(load_pnml(DATA / 'woped_xor_and.pnml'))


def test_pm4py_file():
    net = load_pnml(DATA / 'pm4py_tau.pnml')
    assert net.id == 'net1' and net.type.endswith('pnmlcoremodel')
    assert list(net.pages) == ['n0']
    assert net.initial_marking() == Marking(source=1)
    assert net.final_markings == [Marking(sink=1)]
    assert net.transitions['register'].name == 'register request'
    tau = net.transitions['skip'].extras[0]
    assert tau.attrib['activity'] == '$invisible$'
    assert check_soundness(net).sound


@pytest.mark.parametrize('name', ['iso_pages_weighted', 'woped_xor_and', 'pm4py_tau', 'unsound_deadlock'])
def test_round_trip_keeps_structure_and_extras(name, tmp_path):
    net = load_pnml(DATA / f'{name}.pnml')
    text = dump_pnml(net)
    again = load_pnml(text)
    assert structure(again) == structure(net)
    # a second round trip is a fixed point
    assert dump_pnml(again) == text
    # toolspecific and graphics blocks come back
    src = (DATA / f'{name}.pnml').read_text()
    for marker in ('displayProbabilityPosition', 'treeWidthRight', 'transitionResource', '$invisible$',
                   'colour rgb', '<offset x="40" y="160"/>'):
        if marker in src:
            assert marker in text, marker
    save_pnml(net, tmp_path / 'x.pnml')
    assert structure(load_pnml(tmp_path / 'x.pnml')) == structure(net)


def test_export_is_iso_ptnet():
    net = parallel_sequences(2, 2)
    text = dump_pnml(net)
    assert f'<pnml xmlns="{NS}">' in text and f'type="{PT}"' in text
    assert '<initialMarking>' in text and '<text>1</text>' in text
    assert '<page id="page0">' in text  # nodes of a net without pages go on one page
    back = load_pnml(text)
    assert structure(back)[2:5] == structure(net)[2:5]
    assert check_soundness(back).sound


def test_export_writes_weights_and_escapes():
    net = PetriNet('e&<1>', 'a "quoted" & <odd> name')
    net.add_place('p', 'x<y', 2)
    net.add_transition('t', 'go & stop')
    net.add_arc('p', 't', 4)
    back = load_pnml(dump_pnml(net))
    assert back.name == 'a "quoted" & <odd> name' and back.id == 'e&<1>'
    assert back.places['p'].name == 'x<y' and back.places['p'].initial == 2
    assert back.arc('p', 't').weight == 4


def test_loads_bytes_and_old_value_labels():
    text = f'''<pnml xmlns="{NS}"><net id="n" type="{PT}"><page id="g">
      <place id="p"><initialMarking><value>2</value></initialMarking></place>
      <transition id="t"/><arc id="a" source="p" target="t"><inscription><value> 2 </value></inscription></arc>
    </page></net></pnml>'''
    net = load_pnml(text.encode())
    assert net.initial_marking() == Marking(p=2) and net.arc('p', 't').weight == 2


def test_net_id_picks_one_of_several_nets():
    one = f'<net id="a" type="{PT}"><page id="ga"><place id="pa"/></page></net>'
    two = f'<net id="b" type="{PT}"><page id="gb"><place id="pb"/></page></net>'
    text = f'<pnml xmlns="{NS}">{one}{two}</pnml>'
    assert list(load_pnml(text, net_id='b').places) == ['pb']
    with pytest.raises(PnmlError, match='holds 2 nets'):
        load_pnml(text)
    with pytest.raises(PnmlError, match="no <net> with id 'c'"):
        load_pnml(text, net_id='c')


def doc(body: str, net_type: str = PT) -> str:
    return f'<?xml version="1.0"?>\n<pnml xmlns="{NS}">\n<net id="n" type="{net_type}">\n<page id="g">\n{body}\n' \
           '</page>\n</net>\n</pnml>\n'


OK_NODES = '<place id="p"/><transition id="t"/>'

BAD = [
    ('not xml', '<pnml><net', None, 'not well-formed XML'),
    ('empty', '', None, 'not well-formed XML'),
    ('wrong root', '<petrinet/>', '<petrinet>', 'root element must be <pnml>'),
    ('foreign namespace', '<pnml xmlns="urn:other"/>', '<pnml>', "namespace 'urn:other'"),
    ('no net', f'<pnml xmlns="{NS}"/>', '<pnml>', 'holds no <net>'),
    ('no type', f'<pnml xmlns="{NS}"><net id="n"/></pnml>', "<net id='n'>", "'type' is missing"),
    ('high-level type', doc(OK_NODES, 'http://www.pnml.org/version-2009/grammar/symmetricnet'), "<net id='n'>",
     'not a P/T net type'),
    ('high-level label', doc('<place id="p"><type><text>Dot</text></type></place>'), '<type>',
     'high-level net label'),
    ('hl marking', doc('<place id="p"><hlinitialMarking><text>1</text></hlinitialMarking></place>'),
     '<hlinitialMarking>', 'high-level'),
    ('declaration', f'<pnml xmlns="{NS}"><net id="n" type="{PT}"><declaration/></net></pnml>', '<declaration>',
     'high-level'),
    ('place without id', doc('<place/>'), '<place>', "'id' is missing"),
    ('duplicate id', doc('<place id="p"/><transition id="p"/>'), "<transition id='p'>", 'used twice'),
    ('arc to nowhere', doc(OK_NODES + '<arc id="a" source="p" target="zz"/>'), "<arc id='a'>",
     "target 'zz' is not a place or transition"),
    ('place to place', doc(OK_NODES + '<place id="q"/><arc id="a" source="p" target="q"/>'), "<arc id='a'>",
     'not two places'),
    ('duplicate arc', doc(OK_NODES + '<arc id="a" source="p" target="t"/><arc id="b" source="p" target="t"/>'),
     "<arc id='b'>", 'duplicates arc'),
    ('arc without source', doc(OK_NODES + '<arc id="a" target="t"/>'), "<arc id='a'>", "'source' is missing"),
    ('negative marking', doc('<place id="p"><initialMarking><text>-1</text></initialMarking></place>'),
     '<initialMarking>', 'must be >= 0'),
    ('text marking', doc('<place id="p"><initialMarking><text>two</text></initialMarking></place>'),
     '<initialMarking>', 'must be an integer'),
    ('zero weight', doc(OK_NODES + '<arc id="a" source="p" target="t"><inscription><text>0</text></inscription>'
                        '</arc>'), '<inscription>', 'must be >= 1'),
    ('label without text', doc('<place id="p"><initialMarking/></place>'), '<initialMarking>', 'has no <text>'),
    ('two names', doc('<place id="p"><name><text>a</text></name><name><text>b</text></name></place>'),
     '<name>', 'two <name> labels'),
    ('dangling reference', doc(OK_NODES + '<referencePlace id="r" ref="nope"/><arc id="a" source="r" target="t"/>'),
     "<referencePlace id='r'>", "refers to 'nope'"),
    ('reference of the wrong kind', doc(OK_NODES + '<referencePlace id="r" ref="t"/>'
                                        '<arc id="a" source="r" target="t"/>'), "<referencePlace id='r'>",
     'must refer to a place'),
    ('reference cycle', doc(OK_NODES + '<referencePlace id="r1" ref="r2"/><referencePlace id="r2" ref="r1"/>'
                            '<arc id="a" source="r1" target="t"/>'), "<arc id='a'>", 'reference cycle'),
    ('entities', '<!DOCTYPE pnml [<!ENTITY x "y">]><pnml/>', None, 'entities'),
    ('bad final marking', doc(OK_NODES).replace('</net>', '<finalmarkings><marking><place idref="zz"><text>1</text>'
                                                '</place></marking></finalmarkings></net>'), "<place idref='zz'>",
     "names 'zz'"),
]


@pytest.mark.parametrize(('case', 'text', 'element', 'reason'), BAD, ids=[b[0] for b in BAD])
def test_bad_pnml_is_refused_with_element_and_reason(case, text, element, reason):
    with pytest.raises(PnmlError) as info:
        load_pnml(text.encode())
    err = info.value
    assert reason in err.reason, err
    if element is not None:
        assert err.element == element
        assert err.line >= 1
    assert err.reason in str(err)


def test_error_names_the_line():
    text = doc(OK_NODES + '\n\n<arc id="a" source="p" target="zz"/>')
    with pytest.raises(PnmlError) as info:
        load_pnml(text)
    assert info.value.line == text.splitlines().index('<arc id="a" source="p" target="zz"/>') + 1
    assert f'<text>:{info.value.line}: <arc id=\'a\'>' in str(info.value)


def test_missing_file_is_a_pnml_error(tmp_path):
    with pytest.raises(PnmlError, match='cannot read'):
        load_pnml(tmp_path / 'nope.pnml')


def test_unknown_labels_are_kept_but_ignored():
    text = doc('<place id="p"><myLabel a="1">hello<b/>world</myLabel></place><transition id="t">'
               '<toolspecific tool="X" version="1"><x:deep xmlns:x="urn:x" x:attr="v"/></toolspecific>'
               '</transition><arc id="a" source="p" target="t"/>')
    net = load_pnml(text)
    out = dump_pnml(net)
    assert '<myLabel a="1">hello<b/>world</myLabel>' in out
    assert 'urn:x' in out and 'attr="v"' in out
    assert structure(load_pnml(out)) == structure(net)
