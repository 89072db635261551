"""
A client of Foxglove's WebSocket protocol, written from the protocol, not from the SDK.

It speaks what the Foxglove app speaks to a server (subprotocol ``foxglove.sdk.v1`` or
the older ``foxglove.websocket.v1``): JSON text frames for the control plane
(``serverInfo``, ``advertise``, ``subscribe``, ``getParameters``, ``setParameters``,
``status``, ``advertiseServices``, the client's own ``advertise``), binary frames for
data (server: 0x01 message data, 0x02 time, 0x03 service call response; client: 0x01
message data, 0x02 service call request), all little endian.
"""

from __future__ import annotations

import collections
import contextlib
import json
import struct
import time
from typing import Any, Callable

from websockets.sync.client import connect
from websockets.typing import Subprotocol

SUBPROTOCOLS = [Subprotocol('foxglove.sdk.v1'), Subprotocol('foxglove.websocket.v1')]


class FoxgloveClient:
    """One connection; every frame received is kept, by kind."""

    def __init__(self, url: str, timeout: float = 10.0) -> None:
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            url, subprotocols=SUBPROTOCOLS, open_timeout=timeout, max_size=None))
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}     # by topic
        self.services: dict[str, dict[str, Any]] = {}     # by name
        self.texts: list[dict[str, Any]] = []             # every JSON frame
        self.messages: dict[int, list[tuple[int, bytes]]] = collections.defaultdict(list)
        self.times: list[int] = []
        self.subscriptions: dict[str, int] = {}           # topic -> subscription id
        self.replies: dict[int, tuple[str, bytes]] = {}   # call id -> (encoding, payload)
        self._next_id = 0

    def close(self) -> None:
        self._stack.close()

    def _id(self) -> int:
        self._next_id += 1
        return self._next_id

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            message = json.loads(frame)
            self.texts.append(message)
            op = message['op']
            if op == 'serverInfo':
                self.server_info = message
            elif op == 'advertise':
                for channel in message['channels']:
                    self.channels[channel['topic']] = channel
            elif op == 'advertiseServices':
                for service in message['services']:
                    self.services[service['name']] = service
            return
        opcode = frame[0]
        if opcode == 0x01:
            subscription, log_time = struct.unpack_from('<IQ', frame, 1)
            self.messages[subscription].append((log_time, bytes(frame[13:])))
        elif opcode == 0x02:
            self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        elif opcode == 0x03:
            _, call, length = struct.unpack_from('<III', frame, 1)
            encoding = frame[13:13 + length].decode()
            self.replies[call] = (encoding, bytes(frame[13 + length:]))

    def pump_until(self, done: Callable[[], bool], timeout: float = 10.0) -> None:
        """Receive frames until ``done()``; AssertionError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not done():
            left = deadline - time.monotonic()
            assert left > 0, 'timed out waiting for the server'
            try:
                self._take(self.ws.recv(timeout=min(left, 0.5)))
            except TimeoutError:
                pass

    def pump_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.pump_until(lambda: time.monotonic() >= end, seconds + 1.0)

    def send(self, op: str, **fields: Any) -> None:
        self.ws.send(json.dumps({'op': op, **fields}))

    def subscribe(self, topic: str) -> int:
        """Subscribe to ``topic`` once it is advertised; return the subscription id."""
        # One subscription per channel and client (the protocol refuses a second).
        if topic in self.subscriptions:
            return self.subscriptions[topic]
        self.pump_until(lambda: topic in self.channels)
        subscription = self._id()
        self.subscriptions[topic] = subscription
        self.send('subscribe', subscriptions=[
            {'id': subscription, 'channelId': self.channels[topic]['id']}])
        return subscription

    def texts_of(self, op: str) -> list[dict[str, Any]]:
        return [t for t in self.texts if t['op'] == op]

    def parameters(self, names: list[str]) -> dict[str, Any]:
        """Return the server's reply to getParameters, as {name: value}."""
        request = f'get{self._id()}'
        self.send('getParameters', parameterNames=names, id=request)
        return self._parameter_reply(request)

    def set_parameters(self, values: dict[str, Any]) -> dict[str, Any]:
        """Set ``values``; return the server's parameterValues reply as {name: value}."""
        request = f'set{self._id()}'
        self.send('setParameters', id=request,
                  parameters=[{'name': n, 'value': v} for n, v in values.items()])
        return self._parameter_reply(request)

    def _parameter_reply(self, request: str) -> dict[str, Any]:
        def reply() -> dict[str, Any] | None:
            found = [t for t in self.texts_of('parameterValues') if t.get('id') == request]
            return found[0] if found else None

        self.pump_until(lambda: reply() is not None)
        answer = reply()
        assert answer is not None
        return {p['name']: p.get('value') for p in answer['parameters']}

    def call_service(self, name: str, payload: bytes, encoding: str = 'cdr',
                     timeout: float = 10.0) -> tuple[str, bytes]:
        """Call service ``name``; return the reply's (encoding, payload)."""
        reply = self.call_raw(name, payload, encoding, timeout)
        assert isinstance(reply, tuple), reply
        return reply

    def call_raw(self, name: str, payload: bytes, encoding: str = 'cdr',
                 timeout: float = 10.0) -> tuple[str, bytes] | dict[str, Any]:
        """Call service ``name``; return the reply, or the serviceCallFailure frame."""
        self.pump_until(lambda: name in self.services)
        call = self._id()
        raw = encoding.encode()
        self.ws.send(struct.pack('<BIII', 0x02, self.services[name]['id'], call, len(raw))
                     + raw + payload)

        def failure() -> dict[str, Any] | None:
            found = [t for t in self.texts_of('serviceCallFailure') if t.get('callId') == call]
            return found[0] if found else None

        self.pump_until(lambda: call in self.replies or failure() is not None, timeout)
        if call in self.replies:
            return self.replies[call]
        found = failure()
        assert found is not None
        return found

    def advertise(self, topic: str, encoding: str, schema_name: str) -> int:
        """Advertise a client channel (ClientPublish); return its id."""
        channel = self._id()
        self.send('advertise', channels=[{'id': channel, 'topic': topic, 'encoding': encoding,
                                          'schemaName': schema_name}])
        return channel

    def publish(self, channel: int, payload: bytes) -> None:
        self.ws.send(struct.pack('<BI', 0x01, channel) + payload)


def cdr_bool(value: bool) -> bytes:
    """Return the CDR (little endian) of a message of one bool (std_srvs/SetBool request)."""
    return b'\x00\x01\x00\x00' + bytes([int(value)])


def cdr_empty() -> bytes:
    """Return the CDR of an empty request as ROS 2 serialises it (one placeholder byte)."""
    return b'\x00\x01\x00\x00\x00'


def decode_bool_string(payload: bytes) -> tuple[bool, str]:
    """Decode a CDR message ``bool success, string message`` (std_srvs responses)."""
    assert payload[:2] == b'\x00\x01', 'not little-endian CDR'
    success = payload[4] != 0
    (length,) = struct.unpack_from('<I', payload, 8)   # the string aligned to 4 after the bool
    return success, payload[12:12 + length - 1].decode()
