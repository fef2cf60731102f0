"""Object types of V2X-Seq-SPD and their mapping to the classes LET-VIC detects and tracks."""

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


@dataclass(frozen=True)
class ClassMapping:
    """Maps SPD object types to model classes.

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
