"""``aimbot view``: an episode in the rerun viewer (raw and augmented images, depth, camera frustums, the
end-effector path, the gripper state over time), written as an ``.rrd`` file. See docs/viewer.md.

Needs ``rerun-sdk`` (``pip install 'aimbot[view]'``), imported only when a recording is written.
"""

from aimbot.viewer.episode import CameraTrack, EpisodeTrack, TrackRecorder, dataset_track
from aimbot.viewer.recording import write_recording

__all__ = ["CameraTrack", "EpisodeTrack", "TrackRecorder", "dataset_track", "write_recording"]
