"""What a recording holds, read back with the mcap reader: topics, their types and message counts, the
time span and the run's metadata (bench/recording_info.py prints it)."""
from __future__ import annotations

from pathlib import Path

from recording.mcap_sink import METADATA_NAME


def summarize(path: Path) -> dict:
    from mcap.reader import make_reader

    path = Path(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        profile = reader.get_header().profile
    stats = summary.statistics
    schemas = summary.schemas
    topics = {}
    for cid, ch in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
        topics[ch.topic] = {"type": schemas[ch.schema_id].name, "encoding": ch.message_encoding,
                            "messages": stats.channel_message_counts.get(cid, 0)}
    span_s = (stats.message_end_time - stats.message_start_time) / 1e9 if stats.message_count else 0.0
    return {"bytes": path.stat().st_size, "messages": stats.message_count, "start_s": stats.message_start_time / 1e9,
            "end_s": stats.message_end_time / 1e9, "span_s": span_s, "topics": topics,
            "metadata": meta.get(METADATA_NAME, {}), "profile": profile}
