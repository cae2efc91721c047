"""Act3D, the ghost-point baseline: its ghost points lie where each level puts them, it learns to
pick the nearest, its checkpoints round-trip, and it refuses what it cannot use."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gravmad_core.data import dataset as K
from gravmad_core.geometry.workspace import WORKSPACE
from gravmad_core.model import preset
from gravmad_core.model.checkpoint import load_checkpoint, save_checkpoint
from gravmad_core.model.modeling_act3d import Act3DPolicy
from gravmad_core.model.policies import make_policy

from test_policy import TINY, make_batch

GHOSTS = dict(TINY, ghost_points=(512, 64, 64), ghost_radii=(0.15, 0.06))


def act3d(**kw) -> Act3DPolicy:
    torch.manual_seed(0)
    policy = make_policy(preset("act3d", **{**GHOSTS, **kw}), WORKSPACE.lower, WORKSPACE.upper)
    assert isinstance(policy, Act3DPolicy)
    return policy


def test_ghost_points_fill_the_workspace_then_each_level_ball():
    policy = act3d()
    g = torch.Generator().manual_seed(0)
    coarse = policy.sample_ghosts(None, 0, 2, g)
    assert coarse.shape == (2, 512, 3) and coarse.abs().max() <= 1 and coarse.min() < -0.8 and coarse.max() > 0.8
    centre = torch.tensor([[0.1, -0.2, 0.3], [-0.5, 0.5, 0.0]])
    for level, radius_m in ((1, 0.15), (2, 0.06)):
        fine = policy.sample_ghosts(centre, level, 2, g)
        metres = policy._metres(fine - centre[:, None]).norm(dim=-1)
        assert fine.shape == (2, 64, 3) and float(metres.max()) <= radius_m + 1e-6 and float(metres.max()) > 0.7 * radius_m


def test_learns_to_pick_at_each_level_the_ghost_point_nearest_the_target():
    """A tiny problem overfit: at each level the winner is (about) the nearest ghost point there was,
    so the error is the finest level's spacing; openness and rotation are learnt."""
    policy = act3d()
    opt = torch.optim.AdamW(policy.parameters(), lr=2e-3)
    batch = make_batch(b=2, seed=1)
    torch.manual_seed(1)
    for _ in range(200):
        loss, terms = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert set(terms) == {"ghosts", "position", "rotation", "open"}
    policy.eval()
    target = policy.normalize_position(batch[K.ACTION_POSITION])
    rows, centre = torch.arange(2), None
    with torch.no_grad():
        ctx = policy.encode_context(batch)
        for level in range(3):
            ghosts = policy.sample_ghosts(centre, level, 2, torch.Generator().manual_seed(level))
            winner = policy.score(ctx, ghosts, level)[1].argmax(dim=1)
            centre = ghosts[rows, winner]
            nearest = policy._metres(ghosts - target[:, None]).norm(dim=-1).min(dim=1).values
            assert (policy._metres(centre - target).norm(dim=-1) < nearest + 0.015).all(), level
    out = policy.predict_action(batch, generator=torch.Generator().manual_seed(0))
    assert float((out["position"] - batch[K.ACTION_POSITION]).norm(dim=-1).max()) < 0.04
    assert np.array_equal((out["open"] > 0.5).numpy(), batch[K.ACTION_OPEN].view(-1).numpy() > 0.5)
    assert torch.allclose(out["rotation"], torch.eye(3).expand(2, 3, 3), atol=0.1)


def test_checkpoint_round_trip_is_exact(tmp_path):
    policy = act3d().eval()
    save_checkpoint(tmp_path / "ckpt", policy)
    loaded, _ = load_checkpoint(tmp_path / "ckpt", expect=policy.config)
    assert isinstance(loaded, Act3DPolicy) and loaded.config == policy.config
    batch = make_batch()
    a = policy.predict_action(batch, generator=torch.Generator().manual_seed(3))
    b = loaded.predict_action(batch, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a["position"], b["position"]) and torch.equal(a["rotation"], b["rotation"])


@pytest.mark.parametrize("bad, message", [
    (dict(guidance="gravmap"), "takes no sub-goal"),
    (dict(ghost_points=(64, 32), ghost_radii=(0.15, 0.06)), "a positive radius"),
    (dict(ghost_radii=(0.15, 0.0)), "a positive radius"),
    (dict(action_head="voxels"), "action_head must be one of"),
])
def test_configurations_it_cannot_use_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        preset("act3d", **{**GHOSTS, **bad})
