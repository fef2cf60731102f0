"""FFNet (Yu et al., "Flow-Based Feature Fusion for Vehicle-Infrastructure Cooperative 3D Object
Detection", NeurIPS 2023) on the PointPillars pieces, tracked by AB3DMOT.

Modules: :mod:`.config` (``FFNetConfig``, ``FFNetStage``, presets), :mod:`.side_encoder` (one
agent's pillar net + trunk), :mod:`.compressor` (latent encoder / decoder), :mod:`.flow` (the
feature-flow generator, extrapolation, the self-supervised loss), :mod:`.fusion`, :mod:`.message`
(what is sent, serialised), :mod:`.detector` (``FFNet``), :mod:`.training` (stage 2's forward).
See docs/baselines.md.
"""

from letvic.baselines.ffnet.config import CompressorConfig, FFNetConfig, FFNetStage, preset
from letvic.baselines.ffnet.detector import FFNet
from letvic.baselines.ffnet.message import FFNetMessage

__all__ = ["CompressorConfig", "FFNet", "FFNetConfig", "FFNetMessage", "FFNetStage", "preset"]
