"""Reading a run's ``run.mcap`` back with the ``mcap`` reader (and the protobuf decoder of
``mcap-protobuf-support``), as MCAP tooling would."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


@dataclass
class McapContent:
    schemas: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    counts: dict[str, int] = field(default_factory=dict)  # topic -> messages
    start: float = 0.0  # [s] first and last log time
    end: float = 0.0
    per_agent_second: dict[str, set[int]] = field(default_factory=lambda: defaultdict(set))
    statuses: dict[str, set[str]] = field(default_factory=lambda: defaultdict(set))
    logs: list[str] = field(default_factory=list)
    map_size: tuple[int, int] = (0, 0)  # columns, rows
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


def read_mcap(path: Path) -> McapContent:
    """Everything the tests check in ``path`` (which must have its summary: a complete file)."""
    out = McapContent()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, "no summary section"
        stats = summary.statistics
        out.start, out.end = stats.message_start_time / 1e9, stats.message_end_time / 1e9
        for cid, ch in summary.channels.items():
            out.schemas[ch.topic] = summary.schemas[ch.schema_id].name
            out.counts[ch.topic] = stats.channel_message_counts.get(cid, 0)
        out.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/world/bodies":
                for e in decoded.entities:
                    out.per_agent_second[e.id].add(int(message.log_time // 1_000_000_000))
                    out.statuses[e.id].update(kv.value for kv in e.metadata if kv.key == "status")
            elif channel.topic == "/world/events":
                out.logs.append(decoded.message)
            elif channel.topic == "/world/map":
                out.map_size = (decoded.column_count, len(decoded.data) // decoded.row_stride)
    return out
