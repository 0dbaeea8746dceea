"""Dataset sources and sinks: robomimic/LIBERO HDF5, LeRobot v2.1 and v3.0, and the AimBot spec.

Heavy dependencies (h5py, pyarrow, PyAV) are imported inside the functions that use them.
See docs/datasets-formats.md.
"""

from aimbot.datasets.episode import (
    DatasetError,
    DatasetReader,
    DatasetWriter,
    Episode,
    FeatureInfo,
    raw_key,
    replaced_atomically,
)
from aimbot.datasets.hdf5 import Hdf5Reader, Hdf5Writer, to_libero_layout
from aimbot.datasets.inspect import describe, inspect_dataset, open_dataset
from aimbot.datasets.lerobot import (
    OPENPI_LIBERO_FORMAT,
    LeRobotFormat,
    LeRobotReader,
    LeRobotWriter,
    to_openpi_libero,
)
from aimbot.datasets.spec import (
    CameraInputs,
    Spec,
    SpecError,
    check_spec,
    episode_inputs,
    frame_inputs,
    load_spec,
    parse_spec,
    reorient,
    validate_spec,
)
from aimbot.datasets.video import DepthQuantization, VideoCodec

__all__ = [
    "OPENPI_LIBERO_FORMAT",
    "raw_key",
    "CameraInputs",
    "DatasetError",
    "DatasetReader",
    "DatasetWriter",
    "DepthQuantization",
    "Episode",
    "FeatureInfo",
    "Hdf5Reader",
    "Hdf5Writer",
    "LeRobotFormat",
    "LeRobotReader",
    "LeRobotWriter",
    "Spec",
    "SpecError",
    "VideoCodec",
    "check_spec",
    "describe",
    "episode_inputs",
    "frame_inputs",
    "inspect_dataset",
    "load_spec",
    "open_dataset",
    "parse_spec",
    "reorient",
    "replaced_atomically",
    "to_libero_layout",
    "to_openpi_libero",
    "validate_spec",
]
