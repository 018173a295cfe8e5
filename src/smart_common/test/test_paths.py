"""smart_common.paths: the config lookup order, data folders, share folders, errors naming where."""

from __future__ import annotations

from pathlib import Path

import pytest

from smart_common.exceptions import ConfigError
from smart_common.paths import config_dirs, config_file, data_dir, repo_root, share_dir

REPO = Path(__file__).resolve().parents[3]


def test_the_checkout_is_found_around_the_module(monkeypatch):
    monkeypatch.delenv('SMART_ROOT', raising=False)
    assert repo_root() == REPO
    assert config_file('robots.yaml') == REPO / 'config' / 'robots.yaml'
    assert config_dirs()[0] == REPO / 'config'


def test_smart_root_comes_first_and_falls_through_per_file(monkeypatch, tmp_path):
    (tmp_path / 'config').mkdir()
    (tmp_path / 'config' / 'arena.yaml').write_text('arena: {length: 3.0, width: 2.0}\n')
    monkeypatch.setenv('SMART_ROOT', str(tmp_path))
    assert config_dirs()[:2] == [tmp_path / 'config', REPO / 'config']
    assert config_file('arena.yaml') == tmp_path / 'config' / 'arena.yaml'
    assert config_file('robots.yaml') == REPO / 'config' / 'robots.yaml'  # not in SMART_ROOT: the checkout's


def test_a_missing_file_names_what_and_where(monkeypatch, tmp_path):
    monkeypatch.setenv('SMART_ROOT', str(tmp_path))
    with pytest.raises(ConfigError) as err:
        config_file('no_such.yaml')
    assert err.value.file == 'no_such.yaml'
    assert str(tmp_path / 'config') in str(err.value) and str(REPO / 'config') in str(err.value)


@pytest.mark.parametrize('package, folder, probe', [
    ('smart_common', 'kinds', 'robot4l.yaml'),
    ('smart_common', 'moves', 'robot4l/forward.txt'),
    ('smart_control', 'nets', 'goto.pnml'),
    ('smart_sim', 'scenarios', 'example1.yaml'),
])
def test_data_folders_of_the_source_tree(package, folder, probe):
    d = data_dir(package, folder)
    assert d == REPO / 'src' / package / folder
    assert (d / probe).is_file()


def test_a_missing_data_folder_names_what_and_where():
    with pytest.raises(ConfigError, match=r'smart_sim/nothing.*not found; looked in .*src/smart_sim/nothing'):
        data_dir('smart_sim', 'nothing')
    with pytest.raises(ConfigError, match='neither in a source tree nor installed'):
        data_dir('smart_no_such_package', 'data')


def test_share_dir_falls_back_to_ament_prefix_path(monkeypatch, tmp_path):
    # A prefix without an ament index entry: ament_index_python does not know the
    # package, the AMENT_PREFIX_PATH walk finds its share folder by package.xml.
    (tmp_path / 'share' / 'smart_fake').mkdir(parents=True)
    (tmp_path / 'share' / 'smart_fake' / 'package.xml').write_text('<package/>')
    (tmp_path / 'share' / 'smart_fake' / 'data').mkdir()
    assert share_dir('smart_fake') is None
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert share_dir('smart_fake') == tmp_path / 'share' / 'smart_fake'
    assert data_dir('smart_fake', 'data') == tmp_path / 'share' / 'smart_fake' / 'data'


def test_share_dir_without_ament_prefix_path_walks_up_from_the_module(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert share_dir('smart_no_such_package') is None  # no error although ament_index has no search path
