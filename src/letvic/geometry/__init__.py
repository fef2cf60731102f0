"""Geometry: one coordinate convention for the whole project.

Every rigid transform is a 4x4 homogeneous matrix named ``T_<dst>_from_<src>``: it maps a point
expressed in frame ``src`` to frame ``dst`` (``p_dst = T_dst_from_src @ p_src``), so transforms
chain by reading names right to left: ``T_a_from_c = T_a_from_b @ T_b_from_c``.
Units are metres, radians and seconds throughout. Yaw is the rotation about +z, counter-clockwise,
with yaw 0 along +x; box sizes are (l, w, h) with l along the heading.
"""

from letvic.geometry.bev_grid import BEVGrid
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import (
    compose,
    invert,
    is_rigid,
    make_transform,
    orthonormalize,
    rotation_z,
    transform_points,
    transform_vectors,
    wrap_angle,
    yaw_of,
)

__all__ = [
    "BEVGrid",
    "Boxes3D",
    "compose",
    "invert",
    "is_rigid",
    "make_transform",
    "orthonormalize",
    "rotation_z",
    "transform_points",
    "transform_vectors",
    "wrap_angle",
    "yaw_of",
]
