"""A complete MCAP whose summary indexes nothing (no chunk indexes, no statistics: the
`mcap` writer with `index_types=NONE`) reads as its data section holds, not as empty."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from airobots.log.reader import open_log

GOLDEN = Path(__file__).resolve().parents[1] / "golden"


def _rewrite(src: Path, dst: Path, compression: CompressionType) -> None:
    with src.open("rb") as f, dst.open("wb") as out:
        reader = make_reader(f)
        writer = Writer(
            out,
            compression=compression,
            chunk_size=64 * 1024,
            index_types=IndexType.NONE,
            use_statistics=False,
            use_summary_offsets=False,
        )
        header = reader.get_header()
        writer.start(header.profile, header.library)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schemas.get(channel.schema_id, 0),
                    channel.metadata,
                )
            writer.add_message(
                channels[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
            )
        writer.finish()


def _counts(path: Path) -> dict[str, int]:
    with open_log(path) as log:
        return {topic: info.message_count for topic, info in log.channels.items()}


@pytest.mark.parametrize("compression", [CompressionType.LZ4, CompressionType.NONE])
def test_a_summary_without_indexes_reads_every_message(tmp_path, compression) -> None:
    src = GOLDEN / "contact.mcap"
    dst = tmp_path / "no_index.mcap"
    _rewrite(src, dst, compression)
    want = _counts(src)
    assert sum(want.values()) > 20_000
    assert _counts(dst) == want
