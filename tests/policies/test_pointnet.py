"""PointNet encoder: order invariance, masking, shapes."""

import torch

from contactbench.policies.networks import PointNet


def test_permuting_points_does_not_change_the_code():
    torch.manual_seed(0)
    net = PointNet()
    pts = torch.randn(4, 2, 64, 3)
    mask = (torch.rand(4, 2, 64) > 0.3).float()
    perm = torch.randperm(64)
    a = net(pts, mask)
    b = net(pts[..., perm, :], mask[..., perm])
    assert a.shape == (4, 2, 8)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-6)


def test_masked_points_are_ignored_and_empty_clouds_pool_to_zero():
    torch.manual_seed(1)
    net = PointNet()
    pts = torch.randn(1, 64, 3)
    mask = torch.zeros(1, 64)
    mask[0, :10] = 1
    moved = pts.clone()
    moved[0, 10:] += 100.0  # padding rows change, real rows do not
    torch.testing.assert_close(net(pts, mask), net(moved, mask))
    assert not torch.allclose(net(pts), net(moved))  # without the mask they would matter
    empty = net(pts, torch.zeros(1, 64))
    torch.testing.assert_close(empty, net.head(torch.zeros(1, 64)))
