""":class:`~aimbot.torch.DrawCues` as a step of LeRobot 0.4's processor pipelines (``DataProcessorPipeline``).

LeRobot's pipelines accept only subclasses of its ``ProcessorStep``, so the step class is made on first
use, importing LeRobot then: ``import aimbot.torch`` never imports LeRobot.

    from lerobot.processor import DataProcessorPipeline
    from lerobot.processor.converters import batch_to_transition, transition_to_batch
    from aimbot.torch.lerobot_step import draw_cues_step

    pipeline = DataProcessorPipeline(
        steps=[draw_cues_step(draw)], to_transition=batch_to_transition, to_output=transition_to_batch
    )
    batch = pipeline(batch)

The step draws on the transition's observation (LeRobot puts every ``observation.*`` feature there,
camera features included); features it names outside the observation (e.g. a ``jitter_key`` of
``"index"``) are looked up in the transition's complementary data. With ``drop_depth`` the depth
features leave the observation and the pipeline's feature description.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from aimbot.torch.transform import DrawCues


@cache
def _step_class() -> type:
    """The ``ProcessorStep`` subclass, defined once LeRobot is importable."""
    try:
        from lerobot.processor import ProcessorStep
        from lerobot.processor.core import TransitionKey
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError("draw_cues_step needs LeRobot 0.4 (pip install 'lerobot>=0.4')") from error

    class DrawCuesStep(ProcessorStep):
        """Draw AimBot cues on the camera images of a LeRobot transition (see :mod:`aimbot.torch.lerobot_step`)."""

        def __init__(self, draw: DrawCues) -> None:
            self.draw = draw

        def __call__(self, transition: Any) -> Any:
            observation = transition.get(TransitionKey.OBSERVATION) or {}
            extra = transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}
            drawn = self.draw({**extra, **observation})
            out = dict(transition)
            out[TransitionKey.OBSERVATION] = {key: drawn[key] for key in observation if key in drawn}
            return out

        def transform_features(self, features: dict[Any, dict[str, Any]]) -> dict[Any, dict[str, Any]]:
            if not self.draw.drop_depth:
                return features
            depth = {camera.depth for camera in self.draw.cameras}
            return {kind: {k: v for k, v in group.items() if k not in depth} for kind, group in features.items()}

        def get_config(self) -> dict[str, Any]:
            style = self.draw.style
            return {"style": getattr(style, "name", str(style)), "cameras": [c.image for c in self.draw.cameras]}

    return DrawCuesStep


def draw_cues_step(draw: DrawCues) -> Any:
    """A LeRobot ``ProcessorStep`` that applies ``draw`` to each transition's observation (imports LeRobot)."""
    return _step_class()(draw)
