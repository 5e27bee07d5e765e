"""Message types for bags: rosbags typestore (ROS 2 Jazzy), definitions and RIHS01 hashes.

Types the Jazzy store does not know are registered from their ``ros2msg`` schema text (read
from a bag) or from ``share/<pkg>/msg/<Name>.msg`` under ``AMENT_PREFIX_PATH`` (recording).
"""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path
from typing import Any

from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.base import TypesysError
from rosbags.typesys.store import Typestore

from los_mpc_guidance.errors import BagCorruptError, BagError

#: separator rosbag2 puts between the definitions of a ros2msg schema
_SEPARATOR = '=' * 80
_MSG_HEADER = re.compile(r'^MSG: (\S+)$', re.MULTILINE)


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The process-wide ROS 2 Jazzy typestore (types from bags are added to it)."""
    return get_typestore(Stores.ROS2_JAZZY)


def normalise_type(name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``."""
    parts = name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return name


def is_known(typename: str) -> bool:
    """True if the typestore can (de)serialise ``typename``."""
    return normalise_type(typename) in typestore().fielddefs


def register_schema_text(typename: str, text: str) -> None:
    """Register a ros2msg schema (main definition + ``MSG:`` dependencies) in the typestore.

    Raises:
        BagError: the text does not parse as ROS 2 message definitions.
    """
    typename = normalise_type(typename)
    if is_known(typename):
        return
    chunks = [c.strip('\n') for c in text.split(_SEPARATOR)]
    types: dict[str, Any] = {}
    try:
        types.update(get_types_from_msg(chunks[0], typename))
        for chunk in chunks[1:]:
            m = _MSG_HEADER.search(chunk)
            if not m:
                continue
            body = chunk[m.end():].strip('\n')
            types.update(get_types_from_msg(body, normalise_type(m.group(1))))
    except TypesysError as err:
        raise BagError(f'cannot parse the ros2msg schema of {typename}: {err}') from err
    typestore().register(types)


def _find_msg_file(typename: str) -> Path | None:
    """``share/<pkg>/msg/<Name>.msg`` of ``typename`` under AMENT_PREFIX_PATH, if any."""
    pkg, _, name = normalise_type(typename).split('/')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if not prefix:
            continue
        cand = Path(prefix) / 'share' / pkg / 'msg' / f'{name}.msg'
        if cand.is_file():
            return cand
    return None


def ensure_type(typename: str) -> None:
    """Make ``typename`` known, loading it and its dependencies from installed ``.msg`` files.

    Raises:
        BagError: the type (or one of its field types) is neither in the Jazzy store nor
            installed.
    """
    pending = [normalise_type(typename)]
    seen: set[str] = set()
    found: dict[str, Any] = {}
    while pending:
        t = pending.pop()
        if t in seen or is_known(t):
            continue
        seen.add(t)
        path = _find_msg_file(t)
        if path is None:
            raise BagError(f'message type {t} is unknown: not in the ROS 2 Jazzy typestore and '
                           'no share/<pkg>/msg/<Name>.msg under AMENT_PREFIX_PATH')
        try:
            types = get_types_from_msg(path.read_text('utf8'), t)
        except TypesysError as err:
            raise BagError(f'cannot parse {path}: {err}') from err
        found.update(types)
        for _name, (_consts, fields) in types.items():
            for _fname, fdesc in fields:
                pending.extend(_nested_types(fdesc))
    if found:
        typestore().register(found)


def _nested_types(fdesc: Any) -> list[str]:
    """Message type names referenced by a rosbags field description."""
    out: list[str] = []
    if isinstance(fdesc, tuple):
        for item in fdesc:
            if isinstance(item, str) and '/' in item:
                out.append(normalise_type(item))
            elif isinstance(item, tuple):
                out.extend(_nested_types(item))
    return out


def msgdef(typename: str) -> str:
    """The ros2msg schema text of ``typename`` with every dependency (rosbag2 layout)."""
    ensure_type(typename)
    text, _ = typestore().generate_msgdef(normalise_type(typename), ros_version=2)
    return text


def rihs01(typename: str) -> str:
    """The RIHS01 type description hash of ``typename`` (``RIHS01_<64 hex>``)."""
    ensure_type(typename)
    return typestore().hash_rihs01(normalise_type(typename))


def deserialize(data: bytes | memoryview, typename: str) -> Any:
    """Decode CDR bytes into a rosbags message dataclass.

    Raises:
        BagCorruptError: the bytes do not decode as ``typename``.
    """
    try:
        return typestore().deserialize_cdr(bytes(data), normalise_type(typename))
    except (SerdeError, ValueError, IndexError) as err:
        raise BagCorruptError(f'a {typename} message does not decode as CDR: {err}') from err
