"""smart_common.server_thread: an asyncio server in its own thread (start once listening, errors, stop)."""

from __future__ import annotations

import asyncio
import socket
import threading

import pytest

from smart_common.server_thread import ServerThread


class EchoServer:
    """A TCP echo server on a ServerThread; records what its close() saw."""

    def __init__(self, port: int = 0) -> None:
        self.port = port
        self.server: asyncio.AbstractServer | None = None
        self.closed_in: str | None = None
        self.thread = ServerThread('echo-test', self.open, self.close)

    async def open(self) -> int:
        async def echo(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            writer.write(await reader.readline())
            await writer.drain()
            writer.close()

        self.server = await asyncio.start_server(echo, '127.0.0.1', self.port)
        return self.server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        self.closed_in = threading.current_thread().name
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()


def ask(port: int, text: bytes) -> bytes:
    with socket.create_connection(('127.0.0.1', port), timeout=5) as s:
        s.sendall(text)
        return s.makefile('rb').readline()


def test_start_returns_once_listening_and_stop_closes_on_the_loop_thread():
    echo = EchoServer()
    port = echo.thread.start()
    try:
        assert echo.thread.running and echo.thread.loop is not None
        assert ask(port, b'hello\n') == b'hello\n'
    finally:
        echo.thread.stop()
    assert not echo.thread.running and echo.thread.loop is None
    assert echo.closed_in == 'echo-test'  # close() ran in the server's own thread
    with socket.socket() as s:
        assert s.connect_ex(('127.0.0.1', port)) != 0  # nothing listens any more


def test_an_error_of_open_is_raised_in_the_caller_and_leaves_no_thread():
    first = EchoServer()
    port = first.thread.start()
    try:
        busy = EchoServer(port)
        with pytest.raises(OSError):
            busy.thread.start()
        assert not busy.thread.running and busy.closed_in is None
    finally:
        first.thread.stop()


def test_a_server_that_is_not_ready_in_time_raises_timeout_and_is_stopped():
    gate = threading.Event()

    async def slow_open() -> None:
        while not gate.is_set():
            await asyncio.sleep(0.01)

    thread = ServerThread('slow-test', slow_open)
    try:
        with pytest.raises(TimeoutError, match=r'did not start within 0\.2 s'):
            thread.start(timeout=0.2)
    finally:
        gate.set()
        thread.stop()
    assert not thread.running


def test_call_soon_runs_in_the_loop_and_is_a_no_op_after_stop():
    echo = EchoServer()
    echo.thread.start()
    ran = threading.Event()
    where: list[str] = []
    echo.thread.call_soon(lambda: (where.append(threading.current_thread().name), ran.set()))
    assert ran.wait(5) and where == ['echo-test']
    echo.thread.stop()
    echo.thread.call_soon(where.append, 'late')  # no loop: dropped, no error
    assert where == ['echo-test']
    with pytest.raises(RuntimeError, match='already started'):
        echo.thread.start()


def test_tasks_left_running_are_cancelled_at_stop():
    cancelled = threading.Event()

    async def forever() -> None:
        try:
            await asyncio.Event().wait()
        except asyncio.CancelledError:
            cancelled.set()
            raise

    async def open_with_a_task() -> None:
        asyncio.get_running_loop().create_task(forever())

    thread = ServerThread('tasks-test', open_with_a_task)
    thread.start()
    thread.stop()
    assert cancelled.is_set() and not thread.running
