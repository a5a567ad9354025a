"""Object records: the atomic on-disk result of ``pgpose build`` and the store that keys them."""

from pgpose.record.record import FORMAT_VERSION, ObjectRecord, RecordMeta, load_record, write_record
from pgpose.record.store import Checkpoints, InterruptedBuild, RecordInfo, RecordStore, resolve_root

__all__ = [
    "FORMAT_VERSION",
    "Checkpoints",
    "InterruptedBuild",
    "ObjectRecord",
    "RecordInfo",
    "RecordMeta",
    "RecordStore",
    "load_record",
    "resolve_root",
    "write_record",
]
