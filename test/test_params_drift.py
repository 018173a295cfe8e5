"""The shipped parameters files and the docs tables agree with the nodes' config dataclasses.

Regenerate both after changing a dataclass: ``python scripts/params_docs.py --write-docs``.
"""

from __future__ import annotations

from pathlib import Path
import shutil

from params_docs import NODES, file_values, main  # scripts/ (on sys.path: conftest.py)
import pytest
import yaml

from smart_ros.param_spec import WRITE_DOCS_COMMAND, check_file_values, render_table, render_yaml, with_docs_table

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('entry', NODES, ids=[e.node for e in NODES])
def test_parameters_file_keys_and_values_match_the_dataclass(entry):
    doc = yaml.safe_load((ROOT / entry.yaml).read_text())
    assert check_file_values(entry.node, entry.config_classes(), doc) == []


@pytest.mark.parametrize('entry', NODES, ids=[e.node for e in NODES])
def test_parameters_file_comments_are_the_descriptions(entry):
    expected = render_yaml(entry.node, entry.config_classes(), file_values(ROOT, entry), entry.header)
    assert (ROOT / entry.yaml).read_text() == expected, \
        f'{entry.yaml} drifted: {WRITE_DOCS_COMMAND}'


@pytest.mark.parametrize('entry', NODES, ids=[e.node for e in NODES])
def test_docs_table_is_the_generated_one(entry):
    text = (ROOT / entry.doc).read_text()
    assert f'<!-- params:{entry.node} -->' in text, f'{entry.doc} has no <!-- params:{entry.node} --> table'
    assert with_docs_table(text, entry.node, render_table(*entry.config_classes())) == text, \
        f'{entry.doc} table of {entry.node} drifted: {WRITE_DOCS_COMMAND}'


def test_every_parameter_of_every_node_is_documented_once():
    for entry in NODES:
        names = [f for cls in entry.config_classes() for f in cls.__dataclass_fields__]
        assert len(names) == len(set(names)), f'{entry.node}: a parameter is declared twice'


def test_check_fails_on_drift_and_write_docs_repairs_it(tmp_path, capsys):
    for folder in ('config', 'docs'):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    (tmp_path / 'src').mkdir()
    assert main(['--check', '--root', str(tmp_path)]) == 0
    doc = tmp_path / 'docs' / 'gateway.md'
    doc.write_text(doc.read_text().replace('TCP port; 0 = any free port', 'TCP port'))
    cfg = tmp_path / 'config' / 'vision.yaml'
    cfg.write_text(cfg.read_text().replace('    stale_after: 0.3', '    stale_after: -1.0\n    typo: 1'))
    capsys.readouterr()
    assert main(['--check', '--root', str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert 'docs/gateway.md: differs' in out
    assert 'config/vision.yaml: unknown parameter typo' in out
    assert 'config/vision.yaml: stale_after must be positive, not -1.0' in out
    assert main(['--write-docs', '--root', str(tmp_path)]) == 1  # the bad values stay the file's own
    assert 'TCP port; 0 = any free port' in doc.read_text()
