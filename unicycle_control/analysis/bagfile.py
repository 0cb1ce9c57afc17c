"""The rosbag2 directory on disk: ``metadata.yaml`` as rosbag2 Jazzy writes
it, and :func:`reindex`, which rebuilds a bag whose recording was cut short
(SIGKILL, power cut, full disk): no MCAP summary, no ``metadata.yaml``.

``reindex`` reads the MCAP as a stream (the mcap library's StreamReader),
keeps every schema, channel and message up to the first record that is cut
off or damaged, and writes them again with the rosbags writer: an MCAP with
its index and summary, and ``metadata.yaml``. The recorder closes its chunk
every second (``bag_recorder.FLUSH_PERIOD``), so what a crash loses is the
last second at most. In the spirit of ``ros2 bag reindex``, which rebuilds
``metadata.yaml`` from a bag's storage.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

ROS_DISTRO = "jazzy"

_ORDER = ("version", "storage_identifier", "duration", "starting_time", "message_count", "topics_with_message_count",
          "compression_format", "compression_mode", "relative_file_paths", "files", "custom_data", "ros_distro")
_TOPIC_ORDER = ("name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash")
_QOS_ORDER = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
              "liveliness_lease_duration", "avoid_ros_namespace_conventions")
_TIME_ORDER = ("sec", "nsec")
_FILE_ORDER = ("path", "starting_time", "duration", "message_count")


class ReindexError(Exception):
    """The bag cannot be rebuilt (message is one line)."""


def _ordered(d: dict, order: tuple[str, ...]) -> dict:
    return {**{k: d[k] for k in order if k in d}, **{k: v for k, v in d.items() if k not in order}}


def rewrite_metadata(metadata: Path, distro: str = ROS_DISTRO) -> None:
    """Write ``metadata.yaml`` as rosbag2 Jazzy does: its key order, one value
    per line, and ``ros_distro`` set to the distro (rosbags writes ``rosbags``)."""
    import yaml

    info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
    info["ros_distro"] = distro
    topics = []
    for entry in info.get("topics_with_message_count") or []:
        meta = _ordered(entry["topic_metadata"], _TOPIC_ORDER)
        qos = meta.get("offered_qos_profiles")
        if isinstance(qos, list):
            meta["offered_qos_profiles"] = [
                {k: (_ordered(v, _TIME_ORDER) if isinstance(v, dict) else v) for k, v in _ordered(q, _QOS_ORDER).items()}
                for q in qos]
        topics.append({"topic_metadata": meta, "message_count": entry["message_count"]})
    info["topics_with_message_count"] = topics
    info["files"] = [_ordered(f, _FILE_ORDER) for f in info.get("files") or []]
    text = yaml.safe_dump({"rosbag2_bagfile_information": _ordered(info, _ORDER)}, sort_keys=False, width=1 << 20,
                          default_flow_style=False)
    tmp = metadata.with_suffix(".yaml.tmp")
    tmp.write_text(text)
    tmp.replace(metadata)


@dataclass
class Recovered:
    """What :func:`read_stream` found in an MCAP file."""

    schemas: dict  # id -> mcap Schema
    channels: dict  # id -> mcap Channel
    messages: list  # mcap Message records, in file order
    complete: bool  # the file ended with its footer (nothing cut off)
    problem: str = ""  # why the read stopped early


def read_stream(path: Path) -> Recovered:
    """Every record of an MCAP file up to the first one that is cut off or
    damaged (a crash leaves a truncated tail; chunks are all or nothing)."""
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    out = Recovered({}, {}, [], False)
    with open(path, "rb") as fh:
        reader = StreamReader(fh, validate_crcs=True, record_size_limit=1 << 30)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    out.schemas[record.id] = record
                elif isinstance(record, Channel):
                    out.channels[record.id] = record
                elif isinstance(record, Message):
                    out.messages.append(record)
                elif isinstance(record, Footer):
                    out.complete = True
        except Exception as exc:  # the cut: EndOfFile, a length past the end, a bad CRC, ...
            out.problem = " ".join(str(exc).split()) or type(exc).__name__
    return out


def _rihs01(msgtype: str, msgdef: str) -> str:
    """The RIHS01 type hash of a ``ros2msg`` definition as the bag stores it."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(msgdef, msgtype))
    return store.hash_rihs01(msgtype)


def _offered_qos(channel) -> list:
    from rosbags.rosbag2.metadata import parse_qos

    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return parse_qos(text) if text else []
    except Exception:  # unreadable profiles: the messages matter more
        return []


def reindex_hint(path: Path) -> str:
    return f"if the recording was cut short, rebuild it: unicycle-bag reindex {path}"


def bag_path_problem(path: Path) -> str | None:
    """Why ``path`` cannot be opened as a bag (one line), or None: missing,
    not a rosbag2 directory or .mcap file, no ``metadata.yaml`` (then
    pointing to ``unicycle-bag reindex``), or a file in it that is not a
    regular file (a FIFO would hang the reader)."""
    from ..inputs import InputFileError, regular_file

    if not path.exists():
        return f"no such bag: {path}"
    try:
        if path.is_dir():
            mcaps = sorted(path.glob("*.mcap"))
            if not (path / "metadata.yaml").exists():
                if mcaps:
                    return f"{path} has no metadata.yaml; {reindex_hint(path)}"
                return f"{path} is not a bag: no metadata.yaml"
            regular_file(path / "metadata.yaml", "bag file")
            for mcap in mcaps:
                regular_file(mcap, "bag file")
        else:
            regular_file(path, "bag")
            if path.suffix != ".mcap":
                return f"{path} is not a bag: expected a rosbag2 directory or an .mcap file"
    except InputFileError as exc:
        return str(exc)
    return None


def bag_mcap(bag: Path) -> Path:
    """The one MCAP file of a rosbag2 directory (or ``bag`` itself if it is one)."""
    if bag.is_file():
        if bag.suffix != ".mcap":
            raise ReindexError(f"{bag} is not a bag: expected a rosbag2 directory or an .mcap file")
        return bag
    if not bag.is_dir():
        raise ReindexError(f"no such bag: {bag}")
    files = sorted(p for p in bag.glob("*.mcap") if p.is_file())
    if len(files) != 1:
        raise ReindexError(f"{bag} holds {len(files)} .mcap files, expected one")
    return files[0]


def reindex(bag: str | Path) -> tuple[Path, int, Recovered]:
    """Rebuild ``bag`` (a rosbag2 directory, or an .mcap file, which becomes
    the directory of that name without the suffix, as rosbag2 lays it out)
    from what its MCAP holds: a new MCAP with index and summary, and
    ``metadata.yaml``. Returns (bag directory, messages kept, what was read)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = Path(bag)
    mcap = bag_mcap(bag)
    found = read_stream(mcap)
    if not found.channels:
        raise ReindexError(f"{mcap}: no channel could be read ({found.problem or 'no records'}): nothing to rebuild")
    directory = bag if bag.is_dir() else bag.with_suffix("")
    if not bag.is_dir() and directory.exists():
        raise ReindexError(f"{directory} exists already: not overwriting it")
    work = mcap.parent / f".reindex-{os.getpid()}"
    target = work / directory.name  # the writer names its files after the directory
    try:
        work.mkdir()
        writer = Writer(target, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_custom_data("unicycle_control.reindex", f"rebuilt by unicycle-bag reindex from {mcap.name}")
        conns = {}
        kept = 0
        with writer:
            for cid, channel in sorted(found.channels.items()):
                schema = found.schemas.get(channel.schema_id)
                if schema is None:
                    continue
                msgdef = schema.data.decode()
                conns[cid] = writer.add_connection(
                    channel.topic, schema.name, msgdef=msgdef, rihs01=_rihs01(schema.name, msgdef),
                    serialization_format=channel.message_encoding, offered_qos_profiles=_offered_qos(channel))
            for msg in found.messages:
                conn = conns.get(msg.channel_id)
                if conn is not None:
                    writer.write(conn, msg.log_time, msg.data)
                    kept += 1
        rewrite_metadata(target / "metadata.yaml")
        directory.mkdir(exist_ok=True)
        new_mcap = directory / f"{directory.name}.mcap"
        os.replace(target / new_mcap.name, new_mcap)
        os.replace(target / "metadata.yaml", directory / "metadata.yaml")
        if bag.is_dir() and mcap != new_mcap:  # (a bare .mcap given is kept)
            mcap.unlink()
    except OSError as exc:
        raise ReindexError(f"cannot rebuild {bag}: {exc.strerror or exc}") from None
    except Exception as exc:  # the rosbags writer refusing a channel, ...
        raise ReindexError(f"cannot rebuild {bag}: {' '.join(str(exc).split())}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return directory, kept, found
