"""A minimal WebSocket client (RFC 6455) for the Foxglove live-view test, on loopback.

Just enough of the protocol to talk to the ``foxglove-sdk`` server: the opening
handshake with a sub-protocol, masked client text frames, and reading server frames
(text: JSON ops such as ``serverInfo`` / ``advertise``; binary: message data).
Shares nothing with the server's implementation.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


class WsClient:
    def __init__(self, host: str, port: int, timeout: float = 10.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                   f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                   f"Sec-WebSocket-Version: 13\r\n"
                   f"Sec-WebSocket-Protocol: {', '.join(SUBPROTOCOLS)}\r\n\r\n")
        self.sock.sendall(request.encode())
        self._buffer = b""
        while b"\r\n\r\n" not in self._buffer:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("closed during the handshake")
            self._buffer += chunk
        head, self._buffer = self._buffer.split(b"\r\n\r\n", 1)
        self.response_head = head.decode(errors="replace")
        if " 101 " not in self.response_head.splitlines()[0]:
            raise ConnectionError(f"handshake refused: {self.response_head}")

    def _read(self, n: int) -> bytes:
        while len(self._buffer) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("connection closed")
            self._buffer += chunk
        out, self._buffer = self._buffer[:n], self._buffer[n:]
        return out

    def recv(self) -> tuple[int, bytes]:
        """The next complete message: (opcode, payload); 1 text, 2 binary."""
        first, second = self._read(2)
        opcode, length = first & 0x0F, second & 0x7F
        if length == 126:
            (length,) = struct.unpack("!H", self._read(2))
        elif length == 127:
            (length,) = struct.unpack("!Q", self._read(8))
        mask = self._read(4) if second & 0x80 else None
        payload = self._read(length)
        if mask:
            payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        if opcode == 9:                       # ping -> pong
            self._send(10, payload)
            return self.recv()
        return opcode, payload

    def _send(self, opcode: int, payload: bytes):
        mask = os.urandom(4)
        n = len(payload)
        header = bytes([0x80 | opcode])
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack("!H", n)
        else:
            header += bytes([0x80 | 127]) + struct.pack("!Q", n)
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def send_json(self, data: dict):
        self._send(1, json.dumps(data).encode())

    def until(self, predicate, timeout: float = 10.0):
        """Receive until predicate(opcode, payload) is true; returns that message."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.sock.settimeout(max(0.05, end - time.monotonic()))
            try:
                opcode, payload = self.recv()
            except TimeoutError:
                break
            if predicate(opcode, payload):
                return opcode, payload
        return None

    def close(self):
        try:
            self._send(8, b"")
        except OSError:
            pass
        self.sock.close()
