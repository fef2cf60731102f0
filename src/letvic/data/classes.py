"""Object types of V2X-Seq-SPD and V2X-Sim 2.0 and their mapping to the classes LET-VIC detects and tracks."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The 10 object types written in SPD label files, in the dataset's spelling.
SPD_TYPES: tuple[str, ...] = (
    "Car", "Truck", "Van", "Bus", "Pedestrian", "Cyclist", "Tricyclist", "Motorcyclist", "Barrowlist",
    "TrafficCone",
)

#: LET-VIC's grouping of SPD types (REFERENCE section 4).
LETVIC_TYPE_TO_CLASS: dict[str, str] = {
    "Car": "car", "Truck": "car", "Van": "car", "Bus": "car",
    "Cyclist": "bicycle", "Tricyclist": "bicycle", "Motorcyclist": "bicycle", "Barrowlist": "bicycle",
    "Pedestrian": "pedestrian",
    "TrafficCone": "traffic_cone",
}

#: V2X-Sim 2.0 (nuScenes category names of its ``category.json``) -> LET-VIC's four classes. The
#: grouping follows nuScenes detection (mmdet3d's ``NuScenesDataset.NameMapping``, which the LET-VIC
#: converter applies, plus ``vehicle.emergency.*``, which it maps to car) folded into our four classes
#: the way SPD's types are: every four-wheeled vehicle -> car, two-wheelers -> bicycle. Categories not
#: listed (barrier, debris, pushable_pullable, bicycle_rack, animal, personal_mobility, stroller,
#: wheelchair, vehicle.ego, the lidarseg stuff classes) are dropped and counted by the reader.
V2XSIM_CATEGORY_TO_CLASS: dict[str, str] = {
    "vehicle.car": "car", "vehicle.truck": "car", "vehicle.bus.bendy": "car", "vehicle.bus.rigid": "car",
    "vehicle.construction": "car", "vehicle.trailer": "car", "vehicle.emergency.ambulance": "car",
    "vehicle.emergency.police": "car",
    "human.pedestrian.adult": "pedestrian", "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian", "human.pedestrian.police_officer": "pedestrian",
    "vehicle.bicycle": "bicycle", "vehicle.motorcycle": "bicycle",
    "movable_object.trafficcone": "traffic_cone",
}

#: the longest side (metres) a label box of any class may have, length or width (annotators swap them
#: with the heading): the largest road objects of SPD's and V2X-Sim's types - an articulated bus
#: (18.75 m), a semi-trailer truck (16.5 m), China's and the EU's length limits (18-18.75 m) - stay
#: well below it. A longer box is an annotation error and is dropped (``implausible_boxes``).
MAX_BOX_LENGTH_M: float = 30.0
#: the tallest label box (metres) of any class: the tallest road vehicles are about 4.5 m
MAX_BOX_HEIGHT_M: float = 10.0


def plausible_size(size: np.ndarray) -> np.ndarray:
    """(N,) bool: which (N, 3) (l, w, h) sizes in metres a road object of any class can have - length
    and width at most ``MAX_BOX_LENGTH_M``, height at most ``MAX_BOX_HEIGHT_M`` (False for NaN). Sizes
    <= 0 are the readers' separate ``zero_size_boxes`` check."""
    size = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    return (size[:, :2] <= MAX_BOX_LENGTH_M).all(axis=1) & (size[:, 2] <= MAX_BOX_HEIGHT_M)


@dataclass(frozen=True)
class ClassMapping:
    """Maps dataset object types (SPD types, V2X-Sim category names) to model classes.

    Attributes:
        type_to_class: SPD type -> class name; types not listed are dropped (and counted) by the reader.
        classes: the ordered class list; a class's index here is its integer label.
    """

    type_to_class: dict[str, str] = field(default_factory=lambda: dict(LETVIC_TYPE_TO_CLASS))
    classes: tuple[str, ...] = ("car", "pedestrian", "bicycle", "traffic_cone")

    def __post_init__(self) -> None:
        unknown = sorted(set(self.type_to_class.values()) - set(self.classes))
        if unknown:
            raise ValueError(f"ClassMapping maps to classes {unknown} that are not in classes={self.classes}")

    def class_of(self, spd_type: str) -> str | None:
        """Class name of an SPD type, or None when the type is not mapped."""
        return self.type_to_class.get(spd_type)

    def index_of(self, class_name: str) -> int:
        try:
            return self.classes.index(class_name)
        except ValueError:
            raise ValueError(f"unknown class {class_name!r}; expected one of {self.classes}") from None


def v2xsim_class_mapping() -> ClassMapping:
    """The :class:`ClassMapping` of V2X-Sim 2.0 category names (``V2XSIM_CATEGORY_TO_CLASS``)."""
    return ClassMapping(type_to_class=dict(V2XSIM_CATEGORY_TO_CLASS))
