"""Pictures of a net: Graphviz DOT text, and SVG/PNG through the ``dot`` program when it is installed.

Places are circles showing their tokens (dots up to three, a number above)
with their name beside them,
transitions are boxes (enabled ones filled), arcs carry their weight when it
is not 1. Labels are the names (ids when unnamed).
"""

from __future__ import annotations

from collections.abc import Mapping
import os
from pathlib import Path
import shutil
import subprocess

from .exceptions import GraphvizMissingError, PetriError
from .net import OMEGA, PetriNet

#: Output formats ``render`` accepts (by file suffix).
FORMATS = ('dot', 'gv', 'svg', 'png', 'pdf')


def _quote(text: str) -> str:
    return '"' + text.replace('\\', '\\\\').replace('"', '\\"').replace('\n', '\\n') + '"'


def _tokens(count: float) -> str:
    if count == OMEGA:
        return 'ω'
    if count == 0:
        return ''
    if count <= 3:
        return '●' * int(count)
    return str(int(count))


def to_dot(net: PetriNet, marking: Mapping[str, int] | None = None, *, rankdir: str = 'LR') -> str:
    """DOT text of the net with ``marking`` drawn (default: the initial marking)."""
    m = net.initial_marking() if marking is None else marking
    enabled = set(net.enabled_transitions(m))
    lines = [f'digraph {_quote(net.name or net.id)} {{', f'  rankdir={rankdir};',
             '  forcelabels=true;', '  node [fontname="Helvetica", fontsize=10];',
             '  edge [fontname="Helvetica", fontsize=9];']
    for p in net.places.values():
        tokens = _tokens(m.get(p.id, 0))
        lines.append(f'  {_quote(p.id)} [shape=circle, fixedsize=true, width=0.5, label={_quote(tokens)}, '
                     f'xlabel={_quote(p.label)}];')
    for t in net.transitions.values():
        style = 'filled' if t.id in enabled else 'solid'
        lines.append(f'  {_quote(t.id)} [shape=box, style={style}, fillcolor="#9fd59f", label={_quote(t.label)}];')
    for a in net.arcs.values():
        attr = f' [label={_quote(str(a.weight))}]' if a.weight != 1 else ''
        lines.append(f'  {_quote(a.source)} -> {_quote(a.target)}{attr};')
    lines.append('}')
    return '\n'.join(lines) + '\n'


def dot_available() -> str | None:
    """Path of the Graphviz ``dot`` program, or None."""
    return shutil.which('dot')


def render(net: PetriNet, path: str | os.PathLike[str], marking: Mapping[str, int] | None = None,
           fmt: str | None = None, timeout: float = 60.0) -> Path:
    """Write the picture to ``path``; the format comes from ``fmt`` or the suffix (dot, gv, svg, png, pdf).

    Raises:
        GraphvizMissingError: an image format was asked for and ``dot`` is not installed.
        PetriError: unknown format, or ``dot`` failed.
    """
    out = Path(path)
    kind = (fmt or out.suffix.lstrip('.') or 'dot').lower()
    if kind not in FORMATS:
        raise PetriError(f'{out}: unknown picture format {kind!r} (use one of {", ".join(FORMATS)})')
    text = to_dot(net, marking)
    if kind in ('dot', 'gv'):
        out.write_text(text, encoding='utf-8')
        return out
    exe = dot_available()
    if exe is None:
        raise GraphvizMissingError(
            f'cannot write {out}: Graphviz "dot" is not installed (not on PATH); install graphviz, '
            f'or write DOT text with a .dot file name')
    try:
        done = subprocess.run([exe, f'-T{kind}', '-o', str(out)], input=text.encode('utf-8'),
                              capture_output=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise PetriError(f'cannot run {exe}: {err}') from err
    if done.returncode != 0:
        raise PetriError(f'dot failed ({done.returncode}): {done.stderr.decode("utf-8", "replace").strip()}')
    return out
