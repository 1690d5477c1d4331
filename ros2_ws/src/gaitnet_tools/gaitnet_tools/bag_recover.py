"""`ros2 bag reindex DIR` (also `python -m gaitnet_tools.bag_recover DIR`): repair a bag.

A recorder killed with SIGKILL (or a power cut) leaves an MCAP file without summary and
footer, and no metadata.yaml. For each such file this streams every complete record out of
it (schemas, channels, and the messages of every complete chunk; a chunk cut short by the
crash is dropped), writes them into a new, fully indexed MCAP under the original name and
keeps the damaged original as `<name>.mcap.truncated`. Complete files are left as they are.
Then metadata.yaml is rebuilt from the files' summaries (what `ros2 bag reindex` does).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
import os
from pathlib import Path
import sys
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from gaitnet_tools.bag_format import (
    CHUNK_SIZE,
    LIBRARY,
    MCAP_MAGIC,
    BagError,
    BagReader,
    TopicInfo,
    dump_yaml,
    metadata_dict,
    parse_qos,
    write_metadata_yaml,
)


@dataclass
class Salvage:
    """What recovery found in one damaged file."""

    path: Path
    messages: int
    start_ns: int
    end_ns: int
    error: str


def _has_summary(path: Path) -> bool:
    try:
        with open(path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
    except Exception:  # truncated files raise struct.error, EndOfFile, McapError...
        return False
    return summary is not None and summary.statistics is not None


def salvage(src: Path, dst: Path) -> Salvage:
    """Copy the complete records of a damaged MCAP `src` into a new indexed MCAP `dst`."""
    schemas: dict[int, Schema] = {}
    new_schema: dict[int, int] = {}
    new_channel: dict[int, int] = {}
    topics: dict[int, TopicInfo] = {}
    count, start, end, error = 0, None, None, ''
    with open(src, 'rb') as stream, open(dst, 'xb') as out:
        writer = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library=LIBRARY)
        try:
            for record in StreamReader(stream, validate_crcs=True,
                                       record_size_limit=1 << 30).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel) and record.id not in new_channel:
                    schema_id = 0
                    if record.schema_id in schemas:
                        if record.schema_id not in new_schema:
                            s = schemas[record.schema_id]
                            new_schema[record.schema_id] = writer.register_schema(
                                s.name, s.encoding, s.data)
                        schema_id = new_schema[record.schema_id]
                    new_channel[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schema_id, record.metadata)
                    schema = schemas.get(record.schema_id)
                    topics[record.id] = TopicInfo(
                        record.topic, schema.name if schema else '', record.message_encoding,
                        parse_qos(record.metadata.get('offered_qos_profiles')),
                        record.metadata.get('topic_type_hash', ''))
                elif isinstance(record, Message) and record.channel_id in new_channel:
                    writer.add_message(new_channel[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                    topics[record.channel_id].message_count += 1
                    count += 1
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = record.log_time if end is None else max(end, record.log_time)
                elif isinstance(record, (DataEnd, Footer)):
                    break
        except Exception as exc:  # the end of a truncated file: struct.error, EndOfFile, ...
            error = f'{type(exc).__name__}: {exc}' if str(exc) else type(exc).__name__
        info = metadata_dict(topics.values(), [(src.name, start or 0, (end or 0) - (start or 0),
                                                 count)])
        writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(info)})
        writer.finish()
    return Salvage(src, count, start or 0, end or 0, error)


def _storage_files(folder: Path) -> list[Path]:
    files = sorted(folder.glob('*.mcap'))
    if not files:
        raise BagError(f"No .mcap file in '{folder}': not a bag folder")
    for f in files:
        with open(f, 'rb') as stream:
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagError(f"'{f}' is not an MCAP file (bad magic)")
    return files


def reindex(path: str | Path) -> tuple[Path, list[Salvage], dict[str, Any]]:
    """Repair every damaged .mcap of a bag folder (or of the folder of a .mcap file) and
    rewrite its metadata.yaml. Returns the folder, the salvage reports and the metadata."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"Bag path '{path}' does not exist")
    folder = path if path.is_dir() else path.parent
    files = _storage_files(folder)
    reports = []
    for f in files:
        if _has_summary(f):
            continue
        backup = f.with_name(f.name + '.truncated')
        tmp = f.with_name('.' + f.name + '.recovering')
        if backup.exists():
            raise BagError(f"'{backup}' already exists: move it away before recovering '{f}'")
        if tmp.exists():
            tmp.unlink()
        report = salvage(f, tmp)
        os.replace(f, backup)
        os.replace(tmp, f)
        reports.append(report)
    return folder, reports, rebuild_metadata(folder, files)


def rebuild_metadata(folder: Path, files: Sequence[Path]) -> dict[str, Any]:
    """metadata.yaml from the summaries of `files` (all must be complete MCAP files)."""
    topics: dict[str, TopicInfo] = {}
    entries = []
    for f in files:
        bag = BagReader(f)
        for name, t in bag.topics.items():
            known = topics.setdefault(name, TopicInfo(
                name, t.type, t.serialization_format, parse_qos(t.offered_qos_profiles),
                t.type_description_hash))
            known.message_count += t.message_count
        entries.append((f.name, bag.start_ns, bag.duration_ns, bag.message_count))
    info = metadata_dict(topics.values(), entries)
    write_metadata_yaml(folder, info)
    return info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='ros2 bag reindex',
        description='Recover a bag whose recorder was killed (no summary, no metadata.yaml) '
                    'and rebuild its metadata.yaml')
    parser.add_argument('bag_directory', help='bag folder (or one of its .mcap files)')
    parser.add_argument('-s', '--storage', default='mcap', choices=['mcap'],
                        help='storage identifier (only mcap)')
    args = parser.parse_args(argv)
    try:
        folder, reports, info = reindex(args.bag_directory)
    except BagError as exc:
        print(f'[ERROR] [ros2bag]: {exc}', file=sys.stderr)
        return exc.code
    for r in reports:
        span = (r.end_ns - r.start_ns) * 1e-9
        print(f"Recovered '{r.path}': {r.messages} messages over {span:.3f} s "
              f"(stopped at: {r.error or 'end of data'}); damaged original kept as "
              f"'{r.path.name}.truncated'")
    topics = len(info['topics_with_message_count'])
    print(f"Wrote '{folder / 'metadata.yaml'}': {info['message_count']} messages on "
          f'{topics} topics')
    return 0


if __name__ == '__main__':
    sys.exit(main())
