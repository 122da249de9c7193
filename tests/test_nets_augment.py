from __future__ import annotations

import torch

from nets.training.train import dihedral


def test_dihedral_moves_inputs_and_targets_together_and_covers_8_symmetries():
    x = torch.arange(2 * 2 * 4 * 4, dtype=torch.float32).reshape(2, 2, 4, 4)
    y = x[:, :1].clone()
    seen = set()
    for k in range(8):
        xa, ya = dihedral(x, y, k)
        assert xa.shape == x.shape and ya.shape == y.shape
        assert torch.equal(xa[:, :1], ya)  # target moved exactly like the map channel
        assert sorted(xa.flatten().tolist()) == sorted(x.flatten().tolist())
        seen.add(tuple(xa[0, 0].flatten().tolist()))
    assert len(seen) == 8
    assert torch.equal(dihedral(x, y, 0)[0], x)
