"""An asyncio server on a private event loop in a daemon thread: start once listening, stop from any thread.

The dashboard's HTTP server and the gateway's TCP server each run their own
asyncio loop beside a ROS executor (which owns the main thread). Both need the
same few steps, written once here:

- :meth:`ServerThread.start` makes the loop in a new daemon thread, runs the
  caller's ``open()`` coroutine there (bind, listen), and returns its result
  once it returned: the server is listening. An exception from ``open()`` is
  raised again in the caller's thread (a busy port: ``OSError``), and a loop
  that is not ready within ``timeout`` raises :class:`TimeoutError`; either
  way the thread is gone.
- :meth:`ServerThread.stop` (any thread) stops the loop, runs the caller's
  ``close()`` coroutine on it (close connections, clean up), cancels what is
  left and closes the loop, then joins the thread.
- :meth:`ServerThread.call_soon` hands a function to the loop from any thread;
  after stop it does nothing.

Between start and stop the loop runs nothing of its own: no timer, no poll.
Standard library only.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
import contextlib
import threading
from typing import Any, Generic, TypeVar

T = TypeVar('T')


class ServerThread(Generic[T]):
    """One asyncio loop in one daemon thread, opened by ``open()`` and closed by ``close()``."""

    def __init__(self, name: str, open: Callable[[], Awaitable[T]],
                 close: Callable[[], Awaitable[None]] | None = None) -> None:
        self.name = name
        self._open = open
        self._close = close
        self._started = False
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ready = threading.Event()
        self._result: T | None = None
        self._error: BaseException | None = None

    @property
    def loop(self) -> asyncio.AbstractEventLoop | None:
        """The server's loop while it runs (None before start and after stop)."""
        loop = self._loop
        return None if loop is None or loop.is_closed() else loop

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, timeout: float = 10.0) -> T:
        """Run ``open()`` on a new loop in a new thread; its result once it returned (the server listens)."""
        if self._started:
            raise RuntimeError(f'{self.name}: already started (a ServerThread runs once)')
        self._started = True
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            self.stop()
            raise TimeoutError(f'{self.name} did not start within {timeout:g} s')
        if self._error is not None:
            self._thread.join(timeout)
            self._thread = None
            raise self._error
        return self._result  # type: ignore[return-value]

    def call_soon(self, fn: Callable[..., Any], *args: Any) -> None:
        """Run ``fn(*args)`` in the loop's thread (from any thread); nothing once the loop is closed."""
        loop = self.loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):  # closed between the check and the call
                loop.call_soon_threadsafe(fn, *args)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop, run ``close()`` on it, close it; wait up to ``timeout`` s for the thread."""
        self.call_soon(self._stop_loop)
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)
            if not thread.is_alive():
                self._thread = None

    def _stop_loop(self) -> None:
        loop = self.loop
        if loop is not None:
            loop.stop()

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        self._loop = loop
        try:
            try:
                self._result = loop.run_until_complete(self._open())
            except BaseException as err:  # reported to start()'s caller, in its thread
                self._error = err
                return
            finally:
                self._ready.set()
            loop.run_forever()
            if self._close is not None:
                loop.run_until_complete(self._close())
        finally:
            self._finish(loop)

    @staticmethod
    def _finish(loop: asyncio.AbstractEventLoop) -> None:
        """Cancel the tasks left, let them end, close the loop."""
        try:
            tasks = [t for t in asyncio.all_tasks(loop) if not t.done()]
            for t in tasks:
                t.cancel()
            if tasks:
                loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.run_until_complete(loop.shutdown_default_executor())
        finally:
            asyncio.set_event_loop(None)
            loop.close()
