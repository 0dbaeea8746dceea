"""Run in LeRobot 0.4's environment (tests/torch/test_lerobot_example.py): DrawCues as a LeRobot processor step.

Checks that ``import aimbot.torch`` leaves LeRobot unimported, that a ``DataProcessorPipeline`` of the step draws
the same pixels as ``DrawCues`` on the collated batch, and that the depth features leave the observation and the
pipeline's feature description. Prints "ok" when all hold.
"""

import sys

import torch

import aimbot.torch
from aimbot.torch.synthetic import FRONT, WRIST, SyntheticFrames

assert "lerobot" not in sys.modules, "import aimbot.torch imported LeRobot"

from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature  # noqa: E402
from lerobot.processor import DataProcessorPipeline  # noqa: E402
from lerobot.processor.converters import batch_to_transition, transition_to_batch  # noqa: E402

from aimbot.torch.lerobot_step import draw_cues_step  # noqa: E402

frames = SyntheticFrames(length=4, width=48, height=48)
batch = torch.utils.data.default_collate([frames[i] for i in range(len(frames))])
draw = SyntheticFrames.draw_cues("default", drop_depth=True)
expected = draw(batch)
pipeline = DataProcessorPipeline(
    steps=[draw_cues_step(draw)], to_transition=batch_to_transition, to_output=transition_to_batch
)
out = pipeline(batch)
for key in (FRONT, WRIST):
    assert torch.equal(out[key], expected[key]), key
    assert not torch.equal(out[key], batch[key]), f"{key}: no cue drawn"
    assert key + "_depth" not in out, key
image = PolicyFeature(type=FeatureType.VISUAL, shape=(3, 48, 48))
features = {PipelineFeatureType.OBSERVATION: {FRONT: image, FRONT + "_depth": image}}
assert set(pipeline.transform_features(features)[PipelineFeatureType.OBSERVATION]) == {FRONT}
print("ok", aimbot.torch.__name__, torch.__version__)
