"""Data layer: locating, downloading and parsing the ETH/UCY recordings (and the SDD files)."""

from crowdenv.data.catalog import (
    EVAL_SPLITS,
    EXTRA_RECORDINGS,
    PARTS,
    SCENE_RECORDINGS,
    SDD_SPLIT,
    SPLITS,
    frame_step_of,
    load_recording,
    official_checkpoint_path,
    raw_recording_path,
    social_stgcnn_checkpoint_path,
    split_files,
)
from crowdenv.data.locate import DataNotFoundError, cache_dir, data_path, registry
from crowdenv.data.trajectories import (
    ANNOTATION_DT,
    FRAME_STEP,
    SDD_FRAME_STEP,
    DataFormatError,
    Recording,
    read_trajectories,
)

__all__ = [
    "ANNOTATION_DT",
    "EVAL_SPLITS",
    "EXTRA_RECORDINGS",
    "FRAME_STEP",
    "PARTS",
    "SCENE_RECORDINGS",
    "SDD_FRAME_STEP",
    "SDD_SPLIT",
    "SPLITS",
    "DataFormatError",
    "DataNotFoundError",
    "Recording",
    "cache_dir",
    "data_path",
    "frame_step_of",
    "load_recording",
    "official_checkpoint_path",
    "raw_recording_path",
    "read_trajectories",
    "registry",
    "social_stgcnn_checkpoint_path",
    "split_files",
]
