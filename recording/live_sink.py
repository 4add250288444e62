"""The live view: the recording's topics served over the Foxglove WebSocket protocol (foxglove-sdk) on
loopback, CDR messages with "ros2msg" schemas, the same bytes the MCAP file gets.

A stream (poses, tf, scans) is built only while a client is subscribed to it (``has_sinks``), so with
nobody watching the run pays for the state topics alone. Those (maps, markers, iterations) are kept,
their latest message each, and sent again when a client subscribes, so a viewer that connects
mid-run sees the map at once rather than at the next iteration.
"""
from __future__ import annotations

import threading

from recording.ros2_defs import definition
from recording.topics import Sink

HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class LiveSink(Sink):
    def __init__(self, port: int = DEFAULT_PORT, name: str = "relaymap"):
        import foxglove

        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._channels: dict[str, object] = {}
        self._latest: dict[str, tuple[bytes, int]] = {}  # state topic -> (data, log time ns)
        self._resend: set[str] = set()
        self._lock = threading.Lock()
        self.server = foxglove.start_server(name=name, host=HOST, port=port, context=self._ctx,
                                            server_listener=_listener(self._subscribed), supported_encodings=["cdr"])
        self.port = self.server.port

    def _subscribed(self, topic: str) -> None:  # on the server's own thread
        with self._lock:
            self._resend.add(topic)

    def _channel(self, topic: str, schema: str):
        ch = self._channels.get(topic)
        if ch is None:
            fg = self._fg
            ch = fg.Channel(topic, message_encoding="cdr", context=self._ctx,
                            schema=fg.Schema(name=schema, encoding="ros2msg", data=definition(schema).encode()))
            self._channels[topic] = ch
        return ch

    def wants(self, topic: str, schema: str, state: bool) -> bool:
        return state or self._channel(topic, schema).has_sinks()

    def write(self, topic: str, schema: str, data: bytes, t: float, state: bool) -> None:
        ns = int(round(t * 1e9))
        if self._resend:
            with self._lock:
                again, self._resend = self._resend, set()
            for name in sorted(again - {topic}):
                if name in self._latest:
                    self._channels[name].log(self._latest[name][0], log_time=self._latest[name][1])
        if state:
            self._latest[topic] = (data, ns)
        self._channel(topic, schema).log(data, log_time=ns)

    def close(self) -> None:
        self.server.stop()


def _listener(on_subscribe):
    """A foxglove ServerListener that reports each subscription's topic (the rest: its defaults)."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            on_subscribe(channel.topic)

    return Listener()


def live_port(text: str) -> int:
    """A --live port: an integer 1..65535 (argparse type)."""
    import argparse

    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number 1-65535, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number 1-65535, got {port}")
    return port
