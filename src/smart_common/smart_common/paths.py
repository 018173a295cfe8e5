"""Where SMART's files are: the shared config folder and the packages' data folders (no ROS).

The one config discovery every part uses::

    config_file('robots.yaml')        # Path of config/robots.yaml; ConfigError naming where it looked
    config_dirs()                      # the candidate config folders, in lookup order
    data_dir('smart_control', 'nets')  # a package's data folder (kinds/, moves/, nets/, scenarios/)
    share_dir('smart_sim')             # <prefix>/share/smart_sim of an installed package, or None

Config lookup order (the first folder that holds the file wins):

1. ``$SMART_ROOT/config`` when ``SMART_ROOT`` is set;
2. the checkout around this module: the nearest parent folder with
   ``config/robots.yaml`` and ``src/``;
3. the installed ``share/smart_common/config`` (setup.py installs the
   repository's ``config/*.yaml`` and ``*.xml`` there).

A package's data folder is the source tree's (``src/<pkg>/<folder>``, next
to the package's module folder) when the package is imported from a source
tree, else ``share/<pkg>/<folder>``.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
from pathlib import Path

from smart_common.exceptions import ConfigError

PACKAGE = 'smart_common'
CONFIG = 'config'


def repo_root() -> Path | None:
    """The checkout around this module: the nearest parent with ``config/robots.yaml`` and ``src/``."""
    for parent in Path(__file__).resolve().parents:
        if (parent / CONFIG / 'robots.yaml').is_file() and (parent / 'src').is_dir():
            return parent
    return None


def _prefix_shares() -> list[Path]:
    """``<prefix>/share`` folders: above this module's site-packages, then of AMENT_PREFIX_PATH."""
    here = Path(__file__).resolve()
    out = [parent / 'share' for parent in here.parents if (parent / 'share').is_dir()]
    out += [Path(p) / 'share' for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return out


def share_dir(package: str) -> Path | None:
    """``<prefix>/share/<package>`` of an installed package, or None when it is not installed.

    Found through ament_index_python when importable, else by walking up from
    this module's site-packages to ``<prefix>/share``, else through the entries
    of ``AMENT_PREFIX_PATH``.
    """
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        pass
    else:
        # OSError: AMENT_PREFIX_PATH unset (the walk below still finds a prefix around this module)
        with contextlib.suppress(PackageNotFoundError, ValueError, OSError):
            return Path(get_package_share_directory(package))
    for share in _prefix_shares():
        if (share / package / 'package.xml').is_file():
            return share / package
    return None


def config_dirs() -> list[Path]:
    """The candidate config folders, in lookup order (see the module docstring)."""
    dirs: list[Path] = []
    env = os.environ.get('SMART_ROOT')
    if env:
        dirs.append(Path(env) / CONFIG)
    root = repo_root()
    if root is not None:
        dirs.append(root / CONFIG)
    share = share_dir(PACKAGE)
    if share is not None:
        dirs.append(share / CONFIG)
    return dirs


def config_file(name: str) -> Path:
    """``config/<name>`` from the first of :func:`config_dirs` that holds it; ConfigError if none does."""
    dirs = config_dirs()
    for folder in dirs:
        if (folder / name).is_file():
            return folder / name
    where = ', '.join(str(d) for d in dirs) or 'nowhere: SMART_ROOT unset, no checkout, smart_common not installed'
    raise ConfigError(name, CONFIG, f'not found; looked in {where}')


def _source_package_dir(package: str) -> Path | None:
    """``src/<package>`` when the package's modules are imported from a source tree (it has package.xml)."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    for location in locations:
        outer = Path(location).resolve().parent
        if (outer / 'package.xml').is_file():
            return outer
    return None


def data_dir(package: str, folder: str) -> Path:
    """A package's data folder: ``src/<package>/<folder>`` of a source tree, else ``share/<package>/<folder>``."""
    looked: list[str] = []
    source = _source_package_dir(package)
    if source is not None:
        if (source / folder).is_dir():
            return source / folder
        looked.append(str(source / folder))
    share = share_dir(package)
    if share is not None:
        if (share / folder).is_dir():
            return share / folder
        looked.append(str(share / folder))
    where = ', '.join(looked) or f'{package} is neither in a source tree nor installed'
    raise ConfigError(f'{package}/{folder}', 'data folder', f'not found; looked in {where}')
