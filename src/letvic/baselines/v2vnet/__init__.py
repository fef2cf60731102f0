"""V2VNet (Wang et al., "V2VNet: Vehicle-to-Vehicle Communication for Joint Perception and
Prediction", ECCV 2020) on the PointPillars pieces, tracked by AB3DMOT.

Modules: :mod:`.config` (``V2VNetConfig``, ``Aggregation``, presets), :mod:`.convgru` (the node
update), :mod:`.message_passing` (the spatially aware graph), :mod:`.message` (what is sent,
serialised), :mod:`.detector` (``V2VNet``). See docs/baselines.md.
"""

from letvic.baselines.v2vnet.config import Aggregation, V2VNetConfig, preset
from letvic.baselines.v2vnet.detector import V2VNet
from letvic.baselines.v2vnet.message import V2VNetMessage

__all__ = ["Aggregation", "V2VNet", "V2VNetConfig", "V2VNetMessage", "preset"]
