"""Data layer: typed frames, object classes, and V2X-Seq-SPD I/O."""

from letvic.data.classes import SPD_TYPES, ClassMapping
from letvic.data.structures import (
    AgentFrame,
    AgentRole,
    Clip,
    CooperativeFrame,
    CooperativePair,
    DatasetSplit,
    ObjectLabels,
    SequenceRecord,
)

__all__ = [
    "SPD_TYPES",
    "AgentFrame",
    "AgentRole",
    "ClassMapping",
    "Clip",
    "CooperativeFrame",
    "CooperativePair",
    "DatasetSplit",
    "ObjectLabels",
    "SequenceRecord",
]
