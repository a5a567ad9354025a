"""Datasets: the OnePose layout reader/writer, its checker and a synthetic data generator.

The synthetic generator lives in :mod:`pgpose.data.synth` and is imported on demand (it needs
trimesh and embree).
"""

from pgpose.data.layout import parse_intrinsics
from pgpose.data.onepose import OnePoseDataset, OnePoseDatasetConfig, find_objects, read_dataset, read_object
from pgpose.data.validate import CheckReport, ObjectSummary, check_dataset
from pgpose.data.writer import write_frame, write_intrinsics, write_object_files, write_object_meta

__all__ = [
    "CheckReport",
    "ObjectSummary",
    "OnePoseDataset",
    "OnePoseDatasetConfig",
    "check_dataset",
    "find_objects",
    "parse_intrinsics",
    "read_dataset",
    "read_object",
    "write_frame",
    "write_intrinsics",
    "write_object_files",
    "write_object_meta",
]
