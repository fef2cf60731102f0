"""Object types of V2X-Seq-SPD and V2X-Sim 2.0 and their mapping to the classes LET-VIC detects and tracks."""

from __future__ import annotations

from dataclasses import dataclass, field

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
