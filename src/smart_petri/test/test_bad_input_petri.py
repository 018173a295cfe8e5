"""Bad PNML (docs/reliability.md, bad-input table): malformed, huge, deeply nested, entity bombs."""

from __future__ import annotations

import pytest

from smart_petri.exceptions import PnmlError
from smart_petri.pnml import load_pnml

NS = 'xmlns="http://www.pnml.org/version-2009/grammar/pnml"'
NET = f'<pnml {NS}><net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="g">{{}}</page></net>' \
      '</pnml>'


@pytest.mark.parametrize(('data', 'reason'), [
    (b'', 'not well-formed XML: no element found'),
    (b'<pnml><net id="a"><place id="p"></net></pnml>', 'not well-formed XML: mismatched tag'),
    (NET.format('<place id="p">').encode()[:-20], 'not well-formed XML'),
    (b'\xff\xfe<pnml/>', 'not well-formed XML'),
    (b'<html><body>hello</body></html>', ''),
    (b'<?xml version="1.0"?><!DOCTYPE l [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;&a;">]><pnml>&b;</pnml>',
     'declares entities'),
    (NET.format('<place id="p"/><place id="p"/>').encode(), "id 'p' is used twice"),
    (NET.format('<arc id="a" source="nowhere" target="p"/><place id="p"/>').encode(), 'nowhere'),
])
def test_malformed_pnml_is_refused_naming_the_reason(data, reason):
    with pytest.raises(PnmlError) as info:
        load_pnml(data)
    assert reason in str(info.value)


def test_deep_nesting_is_an_error_not_a_recursion_crash():
    deep = b'<pnml>' + b'<a>' * 100_000 + b'</a>' * 100_000 + b'</pnml>'
    with pytest.raises(PnmlError, match='nested more than 200 deep'):
        load_pnml(deep)
    pages = NET.format(''.join(f'<page id="x{i}">' for i in range(20_000)) + '</page>' * 20_000).encode()
    with pytest.raises(PnmlError, match='nested more than 200 deep'):
        load_pnml(pages)  # nested pages would recurse in the reader
    some = NET.format(''.join(f'<page id="x{i}">' for i in range(50)) + '<place id="p"/>' + '</page>' * 50)
    assert 'p' in load_pnml(some.encode()).places  # a sane depth still loads


def test_a_net_of_100000_nodes_loads():
    places = ''.join(f'<place id="p{i}"/>' for i in range(50_000))
    transitions = ''.join(f'<transition id="t{i}"/>' for i in range(50_000))
    net = load_pnml(NET.format(places + transitions).encode())
    assert len(net.places) == 50_000 and len(net.transitions) == 50_000
