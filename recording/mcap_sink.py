"""The recording as an MCAP file (the mcap package's writer, ROS 2 profile): one channel per topic with
CDR messages and "ros2msg" schemas, as rosbag2 writes them, so Foxglove, rerun and ros2 bag read it."""
from __future__ import annotations

from pathlib import Path

from recording.ros2_defs import definition
from recording.topics import Sink

METADATA_NAME = "relaymap"


class McapSink(Sink):
    def __init__(self, path: Path, metadata: dict[str, str]):
        from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
        from mcap.writer import CompressionType, Writer

        self._schema_encoding = SchemaEncoding.ROS2
        self._message_encoding = MessageEncoding.CDR
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._w = Writer(self._file, compression=CompressionType.ZSTD)
        self._w.start(profile=Profile.ROS2, library="relaymap")
        self._w.add_metadata(METADATA_NAME, {k: str(v) for k, v in metadata.items()})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._closed = False

    def write(self, topic: str, schema: str, data: bytes, t: float, state: bool) -> None:
        if topic not in self._channels:
            if schema not in self._schemas:
                self._schemas[schema] = self._w.register_schema(schema, self._schema_encoding,
                                                                definition(schema).encode())
            self._channels[topic] = self._w.register_channel(topic, self._message_encoding, self._schemas[schema])
            self._seq[topic] = 0
        ns = int(round(t * 1e9))
        self._w.add_message(self._channels[topic], log_time=ns, data=data, publish_time=ns, sequence=self._seq[topic])
        self._seq[topic] += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._w.finish()
            self._file.close()
