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


def _full_pool(net, pts, mask):
    """The masked pool over every row, padding included (what compact must not change)."""
    feats = net.pointwise(pts)
    keep = mask.unsqueeze(-1) > 0.5
    pooled = torch.where(keep, feats, torch.full_like(feats, -torch.inf)).max(dim=-2).values
    return net.head(torch.where(keep.any(dim=-2), pooled, torch.zeros_like(pooled)))


def test_compacting_the_padding_changes_neither_code_nor_gradient():
    torch.manual_seed(2)
    net = PointNet()
    pts = torch.randn(5, 2, 64, 3)
    mask = torch.zeros(5, 2, 64)
    mask[0, 0, [3, 40, 63]] = 1  # real rows anywhere, not only a prefix
    mask[1, :, :6] = 1
    mask[2, 1, 10:15] = 1  # slot 0 of this cloud is empty
    mask[4] = (torch.rand(2, 64) > 0.9).float()
    torch.testing.assert_close(net(pts, mask), _full_pool(net, pts, mask), rtol=0, atol=1e-6)
    grads = []
    for fn in (net, lambda p, m: _full_pool(net, p, m)):
        net.zero_grad()
        fn(pts, mask).square().sum().backward()
        grads.append([p.grad.clone() for p in net.parameters()])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_compact_cuts_to_the_largest_real_count():
    from contactbench.policies.networks import compact

    pts = torch.arange(2 * 6 * 1, dtype=torch.float32).reshape(2, 6, 1)
    keep = torch.tensor([[False, True, False, True, False, False],
                         [True, False, False, False, False, False]])
    out, k = compact(pts, keep)
    assert out.shape == (2, 2, 1)
    assert out[0, :, 0].tolist() == [1.0, 3.0] and out[1, 0, 0].item() == 6.0
    assert k.tolist() == [[True, True], [True, False]]
    none, k0 = compact(pts, torch.zeros_like(keep))
    assert none.shape == (2, 1, 1) and not k0.any()
