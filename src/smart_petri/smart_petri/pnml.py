"""PNML import and export for P/T nets (ISO/IEC 15909-2).

Reading accepts the standard form (namespace
``http://www.pnml.org/version-2009/grammar/pnml``, net type ``.../ptnet``; no namespace
and WoPeD's ``pnml.woped.org`` are read the same)
and what other tools write: PM4Py (no namespace, type ``.../pnmlcoremodel``,
nodes inside a ``<page>``, ``<finalmarkings>``) and WoPeD (no namespace,
type ``http://www.informatik.hu-berlin.de/top/pntd/ptNetb``, nodes straight
under ``<net>``, ``<graphics>`` and ``<toolspecific tool="WoPeD">`` with
operator, trigger and resource information). Several pages (nested too),
``referencePlace`` / ``referenceTransition`` (resolved to the node they
name), ``<text>`` labels (and the older ``<value>``) are understood.

``<graphics>``, ``<toolspecific>`` and unknown labels are ignored for the
semantics but kept, verbatim, on the node that holds them and written back
by :func:`dump_pnml`. High-level net labels (``type``, ``hlinitialMarking``,
``hlinscription``, ``condition``, ``declaration``) and unknown net types are
refused: the file is not a P/T net.

A document is either loaded whole or refused with a :class:`PnmlError`
naming the element (with its line) and the reason; a net is never half
loaded.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
import os
from pathlib import Path
from xml.parsers import expat

from .exceptions import NetError, PnmlError
from .net import Marking, Page, PetriNet

PNML_NS = 'http://www.pnml.org/version-2009/grammar/pnml'
#: WoPeD's own name for the PNML namespace (its importer maps the standard one and none onto it).
WOPED_NS = 'pnml.woped.org'
_PNML_NAMESPACES = (None, PNML_NS, WOPED_NS)
PTNET_TYPE = 'http://www.pnml.org/version-2009/grammar/ptnet'
CORE_TYPE = 'http://www.pnml.org/version-2009/grammar/pnmlcoremodel'
WOPED_TYPES = ('http://www.informatik.hu-berlin.de/top/pntd/ptNetb',
               'http://www.informatik.hu-berlin.de/top/pntd/ptNet')
#: Net types read as P/T nets.
PT_TYPES = (PTNET_TYPE, CORE_TYPE, 'http://www.pnml.org/version-2009/grammar/ptnet/', *WOPED_TYPES)

# Labels of high-level nets: their presence means the file is not a P/T net.
_HIGH_LEVEL = {'type', 'hlinitialMarking', 'hlinscription', 'condition', 'declaration', 'declarations'}


@dataclass
class XmlNode:
    """An XML element kept verbatim (toolspecific, graphics, unknown labels).

    ``content`` holds character data (str) and child elements in document order.
    """

    tag: str
    ns: str | None = None
    attrib: dict[str, str] = field(default_factory=dict)
    content: list[str | XmlNode] = field(default_factory=list)
    line: int = 0

    def children(self) -> Iterator[XmlNode]:
        """Child elements in order."""
        return (c for c in self.content if isinstance(c, XmlNode))

    def text(self) -> str:
        """The element's own character data (not its children's)."""
        return ''.join(c for c in self.content if isinstance(c, str))

    def child(self, tag: str) -> XmlNode | None:
        """The first child element with this local name."""
        return next((c for c in self.children() if c.tag == tag), None)

    def describe(self) -> str:
        """``<tag id='x'>`` for error messages."""
        key = next((k for k in ('id', 'ref', 'idref', 'tool') if k in self.attrib), None)
        return f"<{self.tag} {key}='{self.attrib[key]}'>" if key else f'<{self.tag}>'


# -- reading ---------------------------------------------------------------------------------


def _label_children(label: XmlNode) -> list[XmlNode]:
    """A label's children other than its text (graphics, toolspecific), kept for re-export."""
    return [c for c in label.children() if c.tag not in ('text', 'value')]


#: Deepest element nesting read (a real net is < 10 deep; the reader and writer recurse per level).
MAX_DEPTH = 200


def _parse_xml(data: bytes, source: str) -> XmlNode:
    parser = expat.ParserCreate(namespace_separator=' ')
    root: list[XmlNode] = []
    stack: list[XmlNode] = []

    def split(name: str) -> tuple[str | None, str]:
        if ' ' in name:
            ns, local = name.split(' ', 1)
            return ns, local
        return None, name

    def start(name: str, attrs: dict[str, str]) -> None:
        if len(stack) >= MAX_DEPTH:
            raise PnmlError(f'elements nested more than {MAX_DEPTH} deep (<{split(name)[1]}>)', source=source,
                            line=parser.CurrentLineNumber)
        ns, local = split(name)
        node = XmlNode(local, ns, dict(attrs), [], parser.CurrentLineNumber)
        if stack:
            stack[-1].content.append(node)
        else:
            root.append(node)
        stack.append(node)

    def end(_name: str) -> None:
        stack.pop()

    def chars(data: str) -> None:
        if stack:
            content = stack[-1].content
            if content and isinstance(content[-1], str):
                content[-1] += data
            else:
                content.append(data)

    def no_entities(*_args: object) -> None:
        raise PnmlError('the document declares entities, which PNML does not use', source=source,
                        line=parser.CurrentLineNumber)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    parser.EntityDeclHandler = no_entities
    try:
        parser.Parse(data, True)
    except expat.ExpatError as err:
        raise PnmlError(f'not well-formed XML: {expat.ErrorString(err.code)} (column {err.offset + 1})',
                        line=err.lineno, source=source) from err
    if not root:
        raise PnmlError('the document is empty', source=source)
    return root[0]


def _read_source(path_or_text: str | bytes | os.PathLike[str]) -> tuple[bytes, str]:
    if isinstance(path_or_text, bytes):
        return path_or_text, '<text>'
    if isinstance(path_or_text, str) and path_or_text.lstrip().startswith('<'):
        return path_or_text.encode('utf-8'), '<text>'
    path = Path(path_or_text)
    try:
        return path.read_bytes(), str(path)
    except OSError as err:
        raise PnmlError(f'cannot read the file: {err.strerror or err}', source=str(path)) from err


class _Reader:
    """Builds a PetriNet from a parsed <net> element, collecting nodes from every page."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.refs: dict[str, tuple[XmlNode, str]] = {}  # reference id -> (element, kind)

    def fail(self, node: XmlNode, reason: str) -> PnmlError:
        return PnmlError(reason, node.describe(), node.line, self.source)

    def check_ns(self, node: XmlNode) -> None:
        if node.ns not in _PNML_NAMESPACES:
            raise self.fail(node, f'element in namespace {node.ns!r}; expected {PNML_NS!r} (or none)')

    def required(self, node: XmlNode, attr: str) -> str:
        value = node.attrib.get(attr, '').strip()
        if not value:
            raise self.fail(node, f'the required attribute {attr!r} is missing or empty')
        return value

    def label_text(self, label: XmlNode, owner: XmlNode) -> str:
        text = label.child('text')
        if text is None:
            text = label.child('value')  # pre-2009 PNML
        if text is None:
            raise self.fail(label, f'label of {owner.describe()} has no <text>')
        return text.text().strip()

    def read_name(self, target: PetriNet | Page, label: XmlNode, owner: XmlNode) -> None:
        """The <name> label of a net or page: its text, and its other children kept for re-export."""
        target.name = self.label_text(label, owner)
        kept = _label_children(label)
        if kept:
            target.label_extras['name'] = kept

    def label_int(self, label: XmlNode, owner: XmlNode, minimum: int, what: str) -> int:
        raw = self.label_text(label, owner)
        try:
            value = int(raw)
        except ValueError:
            raise self.fail(label, f'{what} of {owner.describe()} must be an integer, got {raw!r}') from None
        if value < minimum:
            raise self.fail(label, f'{what} of {owner.describe()} must be >= {minimum}, got {value}')
        return value

    def split_labels(self, node: XmlNode, known: set[str]) -> tuple[dict[str, XmlNode], list[XmlNode],
                                                                   dict[str, list[XmlNode]]]:
        """Known labels by tag; the rest (graphics, toolspecific, unknown) kept; label extras kept."""
        labels: dict[str, XmlNode] = {}
        extras: list[XmlNode] = []
        label_extras: dict[str, list[XmlNode]] = {}
        for child in node.children():
            if child.tag in _HIGH_LEVEL and child.ns in _PNML_NAMESPACES:
                raise self.fail(child, f'<{child.tag}> is a high-level net label; this is not a P/T net')
            if child.tag in known and child.ns in _PNML_NAMESPACES:
                if child.tag in labels:
                    raise self.fail(child, f'{node.describe()} has two <{child.tag}> labels')
                labels[child.tag] = child
                kept = _label_children(child)
                if kept:
                    label_extras[child.tag] = kept
            else:
                extras.append(child)
        return labels, extras, label_extras

    def read_net(self, el: XmlNode) -> PetriNet:
        net_id = self.required(el, 'id')
        net_type = el.attrib.get('type', '').strip()
        if not net_type:
            raise self.fail(el, "the required attribute 'type' is missing; a P/T net has type " + PTNET_TYPE)
        if net_type not in PT_TYPES:
            raise self.fail(el, f'net type {net_type!r} is not a P/T net type (accepted: {", ".join(PT_TYPES)})')
        net = PetriNet(net_id)
        net.type = net_type
        nodes: list[tuple[XmlNode, str | None]] = []  # place/transition/arc elements with their page
        finals: list[XmlNode] = []
        for child in el.children():
            if child.ns not in _PNML_NAMESPACES:
                net.extras.append(child)
            elif child.tag == 'name':
                self.read_name(net, child, el)
            elif child.tag == 'page':
                self.read_page(net, child, None, nodes)
            elif child.tag in ('place', 'transition', 'arc', 'referencePlace', 'referenceTransition'):
                nodes.append((child, None))  # WoPeD writes nodes straight under <net>
            elif child.tag == 'finalmarkings':
                finals.append(child)
            elif child.tag in _HIGH_LEVEL:
                raise self.fail(child, f'<{child.tag}> belongs to high-level nets; this is not a P/T net')
            else:
                net.extras.append(child)
        for node, page in nodes:
            if node.tag in ('place', 'transition'):
                self.read_node(net, node, page)
            elif node.tag in ('referencePlace', 'referenceTransition'):
                ref_id = self.required(node, 'id')
                self.required(node, 'ref')
                if ref_id in self.refs:
                    raise self.fail(node, f'id {ref_id!r} is used twice')
                self.refs[ref_id] = (node, 'place' if node.tag == 'referencePlace' else 'transition')
        for ref_id, (node, _kind) in self.refs.items():
            if ref_id in net.places or ref_id in net.transitions or ref_id in net.pages:
                raise self.fail(node, f'id {ref_id!r} is used twice')
        for node, page in nodes:
            if node.tag == 'arc':
                self.read_arc(net, node, page)
        for final in finals:
            self.read_finals(net, final)
        return net

    def read_page(self, net: PetriNet, el: XmlNode, parent: str | None,
                  nodes: list[tuple[XmlNode, str | None]]) -> None:
        page_id = self.required(el, 'id')
        try:
            page = net.add_page(page_id, None, parent)
        except NetError as err:
            raise self.fail(el, str(err)) from err
        for child in el.children():
            if child.ns not in _PNML_NAMESPACES:
                page.extras.append(child)
            elif child.tag == 'name':
                self.read_name(page, child, el)
            elif child.tag == 'page':
                self.read_page(net, child, page_id, nodes)
            elif child.tag in ('place', 'transition', 'arc', 'referencePlace', 'referenceTransition'):
                nodes.append((child, page_id))
            elif child.tag in _HIGH_LEVEL:
                raise self.fail(child, f'<{child.tag}> belongs to high-level nets; this is not a P/T net')
            else:
                page.extras.append(child)

    def read_node(self, net: PetriNet, el: XmlNode, page: str | None) -> None:
        node_id = self.required(el, 'id')
        if el.tag == 'place':
            labels, extras, label_extras = self.split_labels(el, {'name', 'initialMarking'})
            initial = 0
            if 'initialMarking' in labels:
                initial = self.label_int(labels['initialMarking'], el, 0, 'initial marking')
        else:
            labels, extras, label_extras = self.split_labels(el, {'name'})
        name = self.label_text(labels['name'], el) if 'name' in labels else None
        try:
            if el.tag == 'place':
                obj = net.add_place(node_id, name or None, initial, page)
            else:
                obj = net.add_transition(node_id, name or None, page)
        except NetError as err:
            raise self.fail(el, str(err)) from err
        obj.extras = extras
        obj.label_extras = label_extras

    def resolve(self, net: PetriNet, el: XmlNode, node_id: str, role: str) -> str:
        """Follow referencePlace/referenceTransition chains to the node they name."""
        seen: list[str] = []
        while node_id in self.refs:
            if node_id in seen:
                raise self.fail(el, f'{role} {node_id!r}: reference cycle {" → ".join([*seen, node_id])}')
            seen.append(node_id)
            ref_el, kind = self.refs[node_id]
            target = ref_el.attrib['ref'].strip()
            if target in self.refs:
                target_kind = self.refs[target][1]
            elif target in net.places:
                target_kind = 'place'
            elif target in net.transitions:
                target_kind = 'transition'
            else:
                raise self.fail(ref_el, f'refers to {target!r}, which is not a node of the net')
            if target_kind != kind:
                raise self.fail(ref_el, f'a reference{kind.capitalize()} must refer to a {kind}; '
                                f'{target!r} is a {target_kind}')
            node_id = target
        return node_id

    def read_arc(self, net: PetriNet, el: XmlNode, page: str | None) -> None:
        arc_id = self.required(el, 'id')
        source = self.resolve(net, el, self.required(el, 'source'), 'source')
        target = self.resolve(net, el, self.required(el, 'target'), 'target')
        labels, extras, label_extras = self.split_labels(el, {'inscription', 'name'})
        weight = 1
        if 'inscription' in labels:
            weight = self.label_int(labels['inscription'], el, 1, 'inscription (arc weight)')
        if arc_id in self.refs:
            raise self.fail(el, f'id {arc_id!r} is used twice')
        try:
            arc = net.add_arc(source, target, weight, arc_id, page)
        except NetError as err:
            raise self.fail(el, str(err)) from err
        arc.extras = extras
        arc.label_extras = label_extras
        if 'name' in labels:
            arc.extras.insert(0, labels['name'])

    def read_finals(self, net: PetriNet, el: XmlNode) -> None:
        for marking in el.children():
            if marking.tag != 'marking':
                raise self.fail(marking, 'expected <marking> inside <finalmarkings>')
            tokens: dict[str, int] = {}
            for place in marking.children():
                ref = self.required(place, 'idref')
                if ref not in net.places:
                    raise self.fail(place, f'final marking names {ref!r}, which is not a place of the net')
                tokens[ref] = self.label_int(place, place, 0, 'final marking')
            net.final_markings.append(Marking(tokens))


def load_pnml(path_or_text: str | bytes | os.PathLike[str], net_id: str | None = None) -> PetriNet:
    """Load a P/T net from a PNML file path, or from PNML text (a str starting with ``<``, or bytes).

    A document with several ``<net>`` elements needs ``net_id`` to pick one.

    Raises:
        PnmlError: the file is unreadable, not well-formed, not PNML, not a P/T
            net, or inconsistent; the message names the element, line and reason.
    """
    data, source = _read_source(path_or_text)
    root = _parse_xml(data, source)
    reader = _Reader(source)
    if root.tag != 'pnml':
        raise reader.fail(root, 'the root element must be <pnml>')
    reader.check_ns(root)
    nets = [c for c in root.children() if c.tag == 'net' and c.ns in _PNML_NAMESPACES]
    if not nets:
        raise reader.fail(root, 'the document holds no <net>')
    if net_id is not None:
        chosen = [n for n in nets if n.attrib.get('id') == net_id]
        if not chosen:
            ids = ', '.join(repr(n.attrib.get('id')) for n in nets)
            raise reader.fail(root, f'no <net> with id {net_id!r} (the document has {ids})')
        el = chosen[0]
    elif len(nets) > 1:
        ids = ', '.join(repr(n.attrib.get('id')) for n in nets)
        raise reader.fail(root, f'the document holds {len(nets)} nets ({ids}); choose one with net_id')
    else:
        el = nets[0]
    return reader.read_net(el)


# -- writing ---------------------------------------------------------------------------------


def _esc(text: str, attr: bool = False) -> str:
    text = text.replace('&', '&amp;').replace('<', '&lt;').replace('>', '&gt;')
    if attr:
        text = text.replace('"', '&quot;').replace('\n', '&#10;').replace('\t', '&#9;')
    return text


class _Writer:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def raw_node(self, node: XmlNode, depth: int, default_ns: str) -> None:
        """Write a kept element; namespaces re-declared where they differ from the default."""
        ns = PNML_NS if node.ns in _PNML_NAMESPACES else node.ns
        attrs = []
        if ns != default_ns:
            attrs.append(f'xmlns="{_esc(ns, True)}"')
        prefixes: dict[str, str] = {}
        for key, value in node.attrib.items():
            if ' ' in key:
                attr_ns, local = key.split(' ', 1)
                if attr_ns == 'http://www.w3.org/XML/1998/namespace':
                    attrs.append(f'xml:{local}="{_esc(value, True)}"')
                    continue
                prefix = prefixes.setdefault(attr_ns, f'n{len(prefixes)}')
                attrs.append(f'xmlns:{prefix}="{_esc(attr_ns, True)}" {prefix}:{local}="{_esc(value, True)}"')
            else:
                attrs.append(f'{key}="{_esc(value, True)}"')
        head = node.tag + (' ' + ' '.join(attrs) if attrs else '')
        pad = '  ' * depth
        kids = list(node.children())
        text = node.text()
        if not node.content or (not kids and not text):
            self.lines.append(f'{pad}<{head}/>')
        elif not kids:
            self.lines.append(f'{pad}<{head}>{_esc(text)}</{node.tag}>')
        elif text.strip():
            # mixed content: keep it on one line exactly as read
            self.lines.append(f'{pad}<{head}>{self.inline(node, ns)}</{node.tag}>')
        else:
            self.lines.append(f'{pad}<{head}>')
            for kid in kids:
                self.raw_node(kid, depth + 1, ns)
            self.lines.append(f'{pad}</{node.tag}>')

    def inline(self, node: XmlNode, ns: str) -> str:
        saved = self.lines
        out = []
        for item in node.content:
            if isinstance(item, str):
                out.append(_esc(item))
            else:
                self.lines = []
                self.raw_node(item, 0, ns)
                out.append(''.join(line.strip() for line in self.lines))
        self.lines = saved
        return ''.join(out)

    def label(self, tag: str, text: str, extras: list[XmlNode], depth: int) -> None:
        pad = '  ' * depth
        self.lines.append(f'{pad}<{tag}>')
        self.lines.append(f'{pad}  <text>{_esc(text)}</text>')
        for node in extras:
            self.raw_node(node, depth + 1, PNML_NS)
        self.lines.append(f'{pad}</{tag}>')


def dump_pnml(net: PetriNet) -> str:
    """The net as a PNML document (ISO/IEC 15909-2 P/T net, one ``<net>``).

    Nodes are written on the page they came from; nodes without a page go on
    one default page. Kept ``graphics`` / ``toolspecific`` / unknown labels
    are written back where they were read. Reference nodes are not written
    (arcs join the nodes they referred to). PM4Py's ``<finalmarkings>`` is
    written back if the net has final markings.
    """
    w = _Writer()
    w.lines.append('<?xml version="1.0" encoding="UTF-8"?>')
    w.lines.append(f'<pnml xmlns="{PNML_NS}">')
    w.lines.append(f'  <net id="{_esc(net.id, True)}" type="{PTNET_TYPE}">')
    if net.name:
        w.label('name', net.name, net.label_extras.get('name', []), 2)
    by_page: dict[str | None, list[tuple[str, object]]] = {}
    for p in net.places.values():
        by_page.setdefault(p.page, []).append(('place', p))
    for t in net.transitions.values():
        by_page.setdefault(t.page, []).append(('transition', t))
    for a in net.arcs.values():
        by_page.setdefault(a.page, []).append(('arc', a))
    children: dict[str | None, list[str]] = {}
    for page in net.pages.values():
        children.setdefault(page.parent, []).append(page.id)

    def write_nodes(items: list[tuple[str, object]], depth: int) -> None:
        pad = '  ' * depth
        for kind, obj in items:
            head = f'{kind} id="{_esc(obj.id, True)}"'
            start = len(w.lines)
            if kind == 'arc':
                head += f' source="{_esc(obj.source, True)}" target="{_esc(obj.target, True)}"'
                if obj.weight != 1 or 'inscription' in obj.label_extras:
                    w.label('inscription', str(obj.weight), obj.label_extras.get('inscription', []), depth + 1)
            else:
                if obj.name:
                    w.label('name', obj.name, obj.label_extras.get('name', []), depth + 1)
                if kind == 'place' and obj.initial:
                    w.label('initialMarking', str(obj.initial), obj.label_extras.get('initialMarking', []), depth + 1)
            for node in obj.extras:
                w.raw_node(node, depth + 1, PNML_NS)
            if len(w.lines) == start:
                w.lines.append(f'{pad}<{head}/>')
            else:
                w.lines.insert(start, f'{pad}<{head}>')
                w.lines.append(f'{pad}</{kind}>')

    def write_page(page_id: str, depth: int) -> None:
        page = net.pages[page_id]
        pad = '  ' * depth
        w.lines.append(f'{pad}<page id="{_esc(page.id, True)}">')
        if page.name:
            w.label('name', page.name, page.label_extras.get('name', []), depth + 1)
        for node in page.extras:
            w.raw_node(node, depth + 1, PNML_NS)
        write_nodes(by_page.get(page_id, []), depth + 1)
        for sub in children.get(page_id, []):
            write_page(sub, depth + 1)
        w.lines.append(f'{pad}</page>')

    loose = by_page.get(None, [])
    if loose or not net.pages:
        w.lines.append(f'    <page id="{_default_page_id(net)}">')
        write_nodes(loose, 3)
        w.lines.append('    </page>')
    for page_id in children.get(None, []):
        write_page(page_id, 2)
    _write_final_markings(w, net)
    for node in net.extras:
        w.raw_node(node, 2, PNML_NS)
    w.lines.append('  </net>')
    w.lines.append('</pnml>')
    return '\n'.join(w.lines) + '\n'


def _default_page_id(net: PetriNet) -> str:
    """``page0``, or the first ``pageN`` no element of the net uses as its id."""
    used = set(net.places) | set(net.transitions) | set(net.arcs) | set(net.pages)
    default, n = 'page0', 0
    while default in used:
        n += 1
        default = f'page{n}'
    return default


def _write_final_markings(w: _Writer, net: PetriNet) -> None:
    """PM4Py's ``<finalmarkings>``, when the net has final markings."""
    if not net.final_markings:
        return
    w.lines.append('    <finalmarkings>')
    for m in net.final_markings:
        w.lines.append('      <marking>')
        for place, count in m.items():
            w.lines.append(f'        <place idref="{_esc(place, True)}">')
            w.lines.append(f'          <text>{count}</text>')
            w.lines.append('        </place>')
        w.lines.append('      </marking>')
    w.lines.append('    </finalmarkings>')


def save_pnml(net: PetriNet, path: str | os.PathLike[str]) -> None:
    """Write :func:`dump_pnml` of the net to a file (UTF-8)."""
    Path(path).write_text(dump_pnml(net), encoding='utf-8')
