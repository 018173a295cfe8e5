"""Numba set-up: a writable on-disk cache and a pure-Python fallback.

Numba caches compiled kernels (``cache=True``) next to the source file, or
when that directory is not writable (an installed, read-only package) in its
user-wide cache directory. We make the choice explicit before numba is first
imported: when ``NUMBA_CACHE_DIR`` is unset and the package directory is not
writable, kernels are cached under ``$XDG_CACHE_HOME/smart_planner/numba``
(``~/.cache/...``). Without numba the kernels run as plain Python (slow but
correct), so the planner never breaks on a missing optional accelerator.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
from typing import Any


def choose_cache_dir(package_dir: Path | None = None) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` to a user cache when the package directory is not writable; return it.

    Leaves an explicit ``NUMBA_CACHE_DIR`` alone. Must run before numba is imported to take effect.
    """
    if os.environ.get('NUMBA_CACHE_DIR'):
        return os.environ['NUMBA_CACHE_DIR']
    here = package_dir or Path(__file__).resolve().parent
    pycache = here / '__pycache__'
    target = pycache if pycache.is_dir() else here
    if os.access(target, os.W_OK):
        return None
    base = Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache')
    cache = base / 'smart_planner' / 'numba'
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # numba then falls back to its own user-wide locator
    os.environ['NUMBA_CACHE_DIR'] = str(cache)
    return str(cache)


choose_cache_dir()

try:
    import numba

    HAVE_NUMBA = True

    def njit(func: Callable[..., Any]) -> Callable[..., Any]:
        """Compile ``func`` in nopython mode with an on-disk cache."""
        return numba.njit(cache=True, nogil=True)(func)

except ImportError:  # pragma: no cover - numba is a pinned requirement
    HAVE_NUMBA = False

    def njit(func: Callable[..., Any]) -> Callable[..., Any]:
        """Without numba: run ``func`` as plain Python."""
        return func
