"""A TCP proxy on loopback that injects the faults a cluster network makes: an HTTP answer
lost on the way back, a connection cut for a few seconds, a partition.

``FaultProxy(target_port)`` listens on a free port and forwards every connection to
``127.0.0.1:target_port``. Faults, switched on while it runs:

- ``drop_answer(prefix)``: the next request whose first line starts with ``prefix`` (``POST
  /api/v1/worker/claim``) reaches the server, and its answer is thrown away: the client's
  connection is closed instead (HTTP/1.1 with ``Content-Length`` bodies, as the API and
  its clients speak it);
- ``cut(seconds)``: every open connection is closed now, and new ones are closed at once,
  for ``seconds`` (a database's link going down and coming back);
- ``partition(seconds)``: connections stay open but nothing passes either way, and new
  ones hang, for ``seconds`` (a host unreachable: its packets are lost, not refused).
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time


def _read_http(sock: socket.socket, buffer: bytearray) -> bytes | None:
    """One HTTP message (headers and a Content-Length body) from ``sock``; None at EOF."""
    while b"\r\n\r\n" not in buffer:
        chunk = sock.recv(65536)
        if not chunk:
            return None
        buffer += chunk
    head_end = buffer.index(b"\r\n\r\n") + 4
    length = 0
    for line in bytes(buffer[:head_end]).split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value.strip())
    while len(buffer) < head_end + length:
        chunk = sock.recv(65536)
        if not chunk:
            return None
        buffer += chunk
    message = bytes(buffer[:head_end + length])
    del buffer[:head_end + length]
    return message


class FaultProxy:
    def __init__(self, target_port: int, *, http: bool = True):
        """``http``: forward message by message (needed by ``drop_answer``); otherwise raw
        bytes (a database's protocol)."""
        self.target = ("127.0.0.1", target_port)
        self.http = http
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.lock = threading.Lock()
        self.drops: list[bytes] = []
        self.dropped = 0
        self.cut_until = 0.0
        self.partition_until = 0.0
        self.sockets: set[socket.socket] = set()
        self.closed = False
        threading.Thread(target=self._accept, daemon=True).start()

    # ---- faults ----------------------------------------------------------------------------

    def drop_answer(self, prefix: str) -> None:
        with self.lock:
            self.drops.append(prefix.encode())

    def cut(self, seconds: float) -> None:
        with self.lock:
            self.cut_until = time.monotonic() + seconds
            for s in list(self.sockets):
                self._close(s)

    def partition(self, seconds: float) -> None:
        with self.lock:
            self.partition_until = time.monotonic() + seconds

    def _held(self) -> None:
        """Wait while a partition lasts."""
        while time.monotonic() < self.partition_until and not self.closed:
            time.sleep(0.05)

    # ---- plumbing --------------------------------------------------------------------------

    def _close(self, s: socket.socket) -> None:
        self.sockets.discard(s)
        with contextlib.suppress(OSError):
            s.shutdown(socket.SHUT_RDWR)
        s.close()

    def _accept(self) -> None:
        while not self.closed:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            if time.monotonic() < self.cut_until:
                client.close()
                continue
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        self._held()
        try:
            server = socket.create_connection(self.target, timeout=30)
        except OSError:
            client.close()
            return
        with self.lock:
            self.sockets |= {client, server}
        try:
            if self.http:
                self._http(client, server)
            else:
                back = threading.Thread(target=self._pipe, args=(server, client), daemon=True)
                back.start()
                self._pipe(client, server)
        finally:
            with self.lock:
                self._close(client)
                self._close(server)

    def _pipe(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while chunk := src.recv(65536):
                self._held()
                dst.sendall(chunk)
        except OSError:
            pass

    def _http(self, client: socket.socket, server: socket.socket) -> None:
        from_client, from_server = bytearray(), bytearray()
        try:
            while (request := _read_http(client, from_client)) is not None:
                self._held()
                server.sendall(request)
                answer = _read_http(server, from_server)
                if answer is None:
                    return
                with self.lock:
                    drop = next((p for p in self.drops if request.startswith(p)), None)
                    if drop is not None:
                        self.drops.remove(drop)
                        self.dropped += 1
                if drop is not None:
                    return          # the server answered; the client never hears it
                self._held()
                client.sendall(answer)
        except OSError:
            pass

    def close(self) -> None:
        self.closed = True
        self.listener.close()
        with self.lock:
            for s in list(self.sockets):
                self._close(s)
