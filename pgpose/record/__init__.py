"""Object records: the atomic on-disk result of ``pgpose build`` and the store that keys them."""

from pgpose.record.record import FORMAT_VERSION, ObjectRecord, RecordMeta, load_record, write_record
from pgpose.record.store import Checkpoints, RecordInfo, RecordStore, UnfinishedBuild, resolve_root

__all__ = [
    "FORMAT_VERSION",
    "Checkpoints",
    "ObjectRecord",
    "RecordInfo",
    "RecordMeta",
    "RecordStore",
    "UnfinishedBuild",
    "load_record",
    "resolve_root",
    "write_record",
]
