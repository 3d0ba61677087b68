"""rosbag2 bag folders: ``metadata.yaml`` beside a finished MCAP file.

``ros2 bag info`` / ``ros2 bag play`` and rosbag2-compatible readers (the ``rosbags``
package among them) open a *folder* that holds the storage files and a
``metadata.yaml`` in rosbag2's format (``rosbag2_bagfile_information``, version 9 as
Jazzy writes it). :func:`write_bag_metadata` writes that file for one finished MCAP
file from the file's own summary (channels, schemas, message counts, time range), so
the folder the file is in becomes a bag. The simulator node records into a folder of
its own per plan (``<output_dir>/<name>/<name>.mcap`` + ``metadata.yaml``) when its
``bag_folder`` parameter is set.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from mcap.reader import make_reader

from .mcap_io import BAG_METADATA_VERSION, bag_metadata_dict

METADATA_VERSION = BAG_METADATA_VERSION     # rosbag2 Jazzy


def bag_metadata(mcap_path: str | os.PathLike) -> dict:
    """The ``metadata.yaml`` content (a dict) describing one finished MCAP file."""
    path = Path(mcap_path)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: no summary (the recording was not finished)")
    stats = summary.statistics
    topics = []
    for channel_id, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        qos = yaml.safe_load(channel.metadata.get("offered_qos_profiles", "") or "[]") or []
        topics.append({
            "topic_metadata": {
                "name": channel.topic,
                "type": schema.name if schema is not None else "",
                "serialization_format": channel.message_encoding,
                "offered_qos_profiles": qos,
                "type_description_hash": channel.metadata.get("topic_type_hash", ""),
            },
            "message_count": int(stats.channel_message_counts.get(channel_id, 0)),
        })
    return {"rosbag2_bagfile_information": bag_metadata_dict(
        [path.name], int(stats.message_start_time), int(stats.message_end_time),
        int(stats.message_count), topics)}


def write_bag_metadata(mcap_path: str | os.PathLike) -> Path:
    """Write ``metadata.yaml`` beside ``mcap_path`` (atomically); returns its path."""
    path = Path(mcap_path)
    out = path.parent / "metadata.yaml"
    tmp = out.with_name(".metadata.yaml.tmp")
    tmp.write_text(yaml.safe_dump(bag_metadata(path), sort_keys=False))
    os.replace(tmp, out)
    return out
