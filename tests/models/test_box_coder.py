import math

import numpy as np
import pytest
import torch

from letvic.geometry.boxes import Boxes3D
from letvic.models.box_coder import boxes_to_tensor, decode, encode, tensor_to_boxes


def test_encode_layout_and_round_trip():
    b = torch.tensor([[1.0, 2.0, -0.5, 4.5, 1.8, 1.6, 0.3, 2.0, -1.0]])
    code = encode(b)
    assert code.shape == (1, 10)
    expect = [1.0, 2.0, math.log(1.8), math.log(4.5), -0.5, math.log(1.6), math.sin(0.3), math.cos(0.3), 2.0, -1.0]
    assert torch.allclose(code[0], torch.tensor(expect), atol=1e-6)
    assert torch.allclose(decode(code), b, atol=1e-5)


def test_round_trip_batched_and_yaw_wrap():
    g = torch.Generator().manual_seed(0)
    b = torch.rand(3, 5, 9, generator=g) * 3 + 0.1
    b[..., 6] = (torch.rand(3, 5, generator=g) * 2 - 1) * 3.1
    assert torch.allclose(decode(encode(b)), b, atol=1e-5)


def test_boxes3d_round_trip():
    boxes = Boxes3D(np.array([[1.0, 2, 3], [4, 5, 6]]), np.array([[4.0, 2, 1.5], [0.5, 0.5, 1.7]]),
                    np.array([0.1, -2.0]), np.array([[1.0, 0.0], [0.0, -0.5]]), "vehicle_lidar")
    t = boxes_to_tensor(boxes)
    assert t.shape == (2, 9)
    back = tensor_to_boxes(t, "vehicle_lidar")
    np.testing.assert_allclose(back.center, boxes.center, atol=1e-6)
    np.testing.assert_allclose(back.size, boxes.size, atol=1e-6)
    np.testing.assert_allclose(back.yaw, boxes.yaw, atol=1e-6)
    np.testing.assert_allclose(back.velocity, boxes.velocity, atol=1e-6)
    assert boxes_to_tensor(Boxes3D.empty()).shape == (0, 9)


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        encode(torch.zeros(2, 8))
    with pytest.raises(ValueError):
        decode(torch.zeros(2, 9))


def test_degenerate_size_stays_finite():
    assert torch.isfinite(encode(torch.zeros(1, 9))).all()
