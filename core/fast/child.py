"""A helper process that a run owns, for work beside the interpreter's lock.

Two streams of small NumPy and torch calls on two threads of one process slowed each other
by half, measured on a 2-core machine: each call needs the interpreter's lock between its
C parts, and the lock is handed back and forth (``docs/environments.md``, "Threads"). In a
process of its own the same work ran beside the caller's at 0.95x its speed alone. The
user of this: the value fit beside the policy step (``core/fast/value_fit.py``).

``Child(code)`` runs ``python -c code`` with ``{fd}`` in ``code`` replaced by its end of a
socket pair, through which the two exchange pickled messages (``Connection``). Not
``multiprocessing``'s spawn, which would run the caller's main script again in the child.
The child inherits the caller's environment and ``sys.path``. It ends with ``close``, or
when the caller's process ends (its ``recv`` then sees the end of the socket), and only
then: it runs in a session of its own and ignores SIGINT, so a Ctrl-C in the terminal
reaches the caller alone, which may then finish its iteration (``regrow up`` stops that
way) with the child still serving it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from typing import Any


class ChildEnded(RuntimeError):
    """The helper process ended while the caller needed it."""


class Child:
    def __init__(self, code: str, name: str):
        """Start ``python -c code`` (``{fd}`` in ``code``: the child's socket); ``name``
        says what it does, in errors."""
        self.name = name
        ours, theirs = socket.socketpair()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        self.process = subprocess.Popen(
            [sys.executable, "-c", code.replace("{fd}", str(theirs.fileno()))], env=env,
            pass_fds=[theirs.fileno()], start_new_session=True)
        theirs.close()
        self._conn: Connection | None = Connection(ours.detach())

    def send(self, message: Any) -> None:
        try:
            self._connection().send(message)
        except OSError:
            raise ChildEnded(f"the {self.name} process has ended ({self.status()})") from None

    def recv(self) -> Any:
        """The child's next message; a child's exception is raised here, chained."""
        try:
            reply = self._connection().recv()
        except (EOFError, OSError):
            raise ChildEnded(f"the {self.name} process ended during its work "
                             f"({self.status()})") from None
        if isinstance(reply, BaseException):
            raise ChildEnded(f"the {self.name} failed in its process") from reply
        return reply

    def status(self) -> str:
        code = self.process.poll()
        return "still running" if code is None else f"exit code {code}"

    def _connection(self) -> Connection:
        if self._conn is None:
            raise ChildEnded(f"the {self.name} process was closed")
        return self._conn

    def close(self) -> None:
        """Close the socket, so the child ends; wait 5 s for it, then kill it."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def serve(fd: int, handle: Any) -> None:
    """The child's side: ``reply = handle(message)`` for each message on socket ``fd``
    until the caller closes it; an exception is sent back instead of a reply. One BLAS
    thread, as in the caller (``core/fast/threads.py``)."""
    from regrow.core.fast.threads import use_one_thread
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    use_one_thread()
    conn = Connection(fd)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = handle(message)
        except Exception as e:   # sent back: the caller raises it
            reply = e
        try:
            conn.send(reply)
        except OSError:
            return
