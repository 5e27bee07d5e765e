"""rosbag2 ``metadata.yaml`` (version 9, ROS 2 Jazzy) and QoS profiles as rosbag2 stores them.

A QoS profile here is a plain dict in the rosbag2 v9 layout (lower-case policy names):
``{'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
'deadline': {'sec': S, 'nsec': N}, 'lifespan': {...}, 'liveliness': 'automatic',
'liveliness_lease_duration': {...}, 'avoid_ros_namespace_conventions': False}``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import yaml

from los_mpc_guidance.errors import BagCorruptError

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
#: rosbag2's "infinite" duration (rmw RMW_DURATION_INFINITE as sec/nsec)
INFINITE_TIME = {'sec': 9223372036, 'nsec': 854775807}

QosDict = dict[str, Any]


def default_qos(reliability: str = 'reliable', durability: str = 'volatile',
                depth: int = 0, history: str = 'unknown') -> QosDict:
    """A QoS dict in rosbag2's v9 layout (defaults are those rosbag2 records for a publisher
    with the usual reliable/volatile profile: depth and history are not discoverable)."""
    return {
        'history': history, 'depth': depth, 'reliability': reliability,
        'durability': durability, 'deadline': dict(INFINITE_TIME),
        'lifespan': dict(INFINITE_TIME), 'liveliness': 'automatic',
        'liveliness_lease_duration': dict(INFINITE_TIME),
        'avoid_ros_namespace_conventions': False,
    }


def qos_to_yaml(profiles: Sequence[QosDict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (YAML list, rosbag2 v9)."""
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def qos_from_yaml(text: str) -> list[QosDict]:
    """Inverse of :func:`qos_to_yaml` (empty or unparsable -> [])."""
    if not text:
        return []
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return [v for v in value if isinstance(v, dict)] if isinstance(value, list) else []


@dataclass
class TopicRecord:
    """One topic of a bag, as metadata.yaml lists it."""

    name: str
    typename: str
    message_count: int = 0
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[QosDict] = field(default_factory=list)
    type_description_hash: str = ''


@dataclass
class FileRecord:
    """One storage file of a bag (path relative to the bag directory)."""

    path: str
    start_ns: int
    duration_ns: int
    message_count: int


def build_metadata(topics: Sequence[TopicRecord], files: Sequence[FileRecord],
                   custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a v9 metadata.yaml."""
    with_msgs = [f for f in files if f.message_count > 0]
    start = min((f.start_ns for f in with_msgs), default=0)
    end = max((f.start_ns + f.duration_ns for f in with_msgs), default=start)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(t.message_count for t in topics),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.typename,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': list(t.offered_qos_profiles),
                'type_description_hash': t.type_description_hash},
             'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{'path': f.path,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': f.duration_ns},
                   'message_count': f.message_count} for f in files],
        'custom_data': dict(custom_data or {}),   # rosbag2 itself writes {} when empty
        'ros_distro': 'jazzy',
    }


def dump_metadata(info: dict[str, Any]) -> str:
    """YAML text of the ``rosbag2_bagfile_information`` mapping (without the top-level key)."""
    return yaml.safe_dump(info, default_flow_style=False, sort_keys=False)


def write_metadata(bag_dir: Path, info: dict[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file + rename)."""
    path = bag_dir / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(dump_metadata({'rosbag2_bagfile_information': info}), 'utf8')
    tmp.replace(path)
    return path


def read_metadata(bag_dir: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of ``bag_dir/metadata.yaml`` (None if absent).

    Raises:
        BagCorruptError: the file is not YAML or lacks the rosbag2 layout.
    """
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        return None
    try:
        doc = yaml.safe_load(path.read_text('utf8'))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise BagCorruptError(f'{path}: not valid YAML ({err.__class__.__name__})') from err
    if not isinstance(doc, dict) or not isinstance(doc.get('rosbag2_bagfile_information'), dict):
        raise BagCorruptError(f'{path}: no rosbag2_bagfile_information mapping')
    info = doc['rosbag2_bagfile_information']
    if not isinstance(info.get('relative_file_paths', []), list):
        raise BagCorruptError(f'{path}: relative_file_paths is not a list')
    return info
