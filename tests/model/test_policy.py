"""The policy: every configuration trains a step, checkpoints round-trip exactly, a tiny
problem is overfit, bad checkpoints and observations are refused with clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gravmad_core.geometry.rotations import matrix_to_rot6d
from gravmad_core.geometry.workspace import WORKSPACE
from gravmad_core.model import PRESETS, preset
from gravmad_core.data import dataset as K
from gravmad_core.model.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from gravmad_core.model.policies import make_policy
from gravmad_core.model.scene_encoder import ScenePolicy

TINY = dict(token_dim=60, num_heads=2, fps_tokens=16, num_layers=1, contrastive_negatives=3)


def make_batch(b: int = 2, p: int = 128, seed: int = 0, gravmap_points: int = 256) -> dict:
    g = torch.Generator().manual_seed(seed)
    lower, upper = torch.tensor(WORKSPACE.lower), torch.tensor(WORKSPACE.upper)
    rand_xyz = lambda *s: lower + torch.rand(*s, 3, generator=g) * (upper - lower)  # noqa: E731
    gravmap = torch.cat([rand_xyz(b, gravmap_points), torch.rand(b, gravmap_points, 2, generator=g)], dim=-1)
    return {
        K.POINTS: rand_xyz(b, p), K.COLORS: torch.rand(b, p, 3, generator=g),
        K.INSTRUCTION: [f"push the {c} button" for c in ("red", "blue", "green", "olive")[:b]],
        K.PROPRIO: torch.cat([rand_xyz(b, 1), torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(b, 1, 4),
                              torch.ones(b, 1, 1)], dim=-1),
        K.GRAVMAP: gravmap,
        K.SUBGOAL_POSITION: rand_xyz(b), K.SUBGOAL_OPEN: torch.randint(0, 2, (b, 1), generator=g).float(),
        K.ACTION_POSITION: rand_xyz(b), K.ACTION_ROT6D: matrix_to_rot6d(torch.eye(3).expand(b, 3, 3)),
        K.ACTION_OPEN: torch.tensor([[1.0], [0.0], [1.0], [0.0]])[:b],
        K.GRAVMAP_NEGATIVES: torch.cat([rand_xyz(b, 3, gravmap_points), torch.rand(b, 3, gravmap_points, 2, generator=g)],
                                     dim=-1),
        K.GRAVMAP_TARGET: rand_xyz(b),
    }


def policy_for(name: str, **kw) -> ScenePolicy:
    torch.manual_seed(0)
    return make_policy(preset(name, **{**TINY, **kw}), WORKSPACE.lower, WORKSPACE.upper)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_configuration_trains_a_step(name):
    policy = policy_for(name)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    loss, terms = policy.compute_loss(make_batch())
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)
    expected = {"position", "rotation", "open"} | ({"ghosts"} if name == "act3d" else set())
    if policy.config.aux_losses:
        expected |= {"aux_position", "aux_open"}
    if policy.config.contrastive:
        expected |= {"contrastive"}
    assert set(terms) == expected


def test_baseline_ignores_the_gravmap_and_gravmad_does_not():
    batch = make_batch()
    other = dict(batch, **{K.GRAVMAP: make_batch(seed=5)[K.GRAVMAP]})
    for name, should_change in (("3d_diffuser_actor", False), ("gravmad", True)):
        policy = policy_for(name).eval()
        a = policy.predict_action(batch, steps=3, generator=torch.Generator().manual_seed(1))["position"]
        b = policy.predict_action(other, steps=3, generator=torch.Generator().manual_seed(1))["position"]
        assert (not torch.allclose(a, b)) == should_change, name


def test_checkpoint_round_trip_is_exact(tmp_path):
    policy = policy_for("gravmad").eval()
    save_checkpoint(tmp_path / "ckpt", policy, extra={"step": 7})
    loaded, meta = load_checkpoint(tmp_path / "ckpt", expect=policy.config)
    assert meta["step"] == 7
    for (k, v), (k2, v2) in zip(policy.state_dict().items(), loaded.state_dict().items()):
        assert k == k2 and torch.equal(v, v2)
    batch = make_batch()
    a = policy.predict_action(batch, steps=4, generator=torch.Generator().manual_seed(3))
    b = loaded.predict_action(batch, steps=4, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a["position"], b["position"]) and torch.equal(a["rotation"], b["rotation"])


def test_bad_checkpoints_are_refused(tmp_path):
    policy = policy_for("gravmad")
    save_checkpoint(tmp_path / "ckpt", policy)
    with pytest.raises(CheckpointError, match="another configuration"):
        load_checkpoint(tmp_path / "ckpt", expect=preset("3d_diffuser_actor", **TINY))
    weights, config = tmp_path / "ckpt" / "model.safetensors", tmp_path / "ckpt" / "config.json"
    data = bytearray(weights.read_bytes())
    data[-5] ^= 0x10  # one bit of one weight
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(tmp_path / "ckpt")
    meta = json.loads(config.read_text())
    del meta["weights_sha256"]  # as a checkpoint written before the checksum existed
    config.write_text(json.dumps(meta))
    weights.write_bytes(bytes(data[:1000]))
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(tmp_path / "ckpt")
    config.write_text(json.dumps({k: v for k, v in meta.items() if k != "policy"}))
    with pytest.raises(CheckpointError, match="no policy"):
        load_checkpoint(tmp_path / "ckpt")
    config.write_text(json.dumps({**meta, "policy": {"token_dim": "many"}}))
    with pytest.raises(CheckpointError, match="does not describe a policy"):
        load_checkpoint(tmp_path / "ckpt")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nowhere")
    with torch.no_grad():
        for v in policy.parameters():
            v.fill_(float("nan"))
    save_checkpoint(tmp_path / "nan", policy)
    with pytest.raises(CheckpointError, match="not finite"):
        load_checkpoint(tmp_path / "nan")


def test_bad_observations_are_clear_errors():
    from gravmad_core.gravmap import GravMapConfig
    from gravmad_core.model.inference import KeyposePredictor

    predictor = KeyposePredictor(policy_for("gravmad"), 128, GravMapConfig())
    K_cam = np.array([[100.0, 0, 32], [0, 100, 32], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.diag([1.0, -1, -1]), [0.3, 0, 1.0]  # looking down at the table
    rgb, depth = np.zeros((64, 64, 3), np.uint8), np.full((64, 64), 0.9)
    proprio = predictor.proprio_row(np.array([0.4, 0, 0.3]), np.array([1.0, 0, 0, 0]), 1.0)[None]
    goal = np.array([0.5, 0.0, 0.1])
    assert np.isfinite(predictor.predict(rgb, depth, K_cam, T, proprio, "push the red button", goal, 0, 1).position).all()
    for bad, match in (
        (dict(depth=np.full((64, 64), np.nan)), "no point"), (dict(depth=np.zeros((64, 64))), "no point"),
        (dict(goal=np.array([np.nan, 0, 0])), "not finite"), (dict(proprio=proprio * np.nan), "proprioception"),
    ):
        args = {"depth": depth, "proprio": proprio, "goal": goal, **bad}
        with pytest.raises(ValueError, match=match):
            predictor.predict(rgb, args["depth"], K_cam, T, args["proprio"], "push the red button", args["goal"], 0, 1)
    batch = make_batch()
    batch[K.POINTS][0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="not finite"):
        policy_for("gravmad").predict_action(batch, steps=2)


def test_overfits_a_tiny_problem():
    """Two observations, two targets: the loss falls and the sampled keyposes land on them."""
    policy = policy_for("gravmad", diffusion_steps=50, contrastive_negatives=1)
    opt = torch.optim.AdamW(policy.parameters(), lr=2e-3)
    batch = make_batch(b=2, seed=1)
    first = None
    for step in range(150):
        loss, _ = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = first if first is not None else float(loss.detach())
    assert float(loss.detach()) < 0.5 * first
    policy.eval()
    out = policy.predict_action(batch, steps=50, generator=torch.Generator().manual_seed(0))
    error = (out["position"] - batch[K.ACTION_POSITION]).norm(dim=-1)
    assert float(error.max()) < 0.08, error
    assert np.array_equal((out["open"] > 0.5).numpy(), batch[K.ACTION_OPEN].view(-1).numpy() > 0.5)


def test_gravmap_frame_positions_round_trip_around_the_lowest_cost_point():
    from gravmad_core.model.modeling_gravmad import gravmap_anchor

    policy = policy_for("gravmad", position_frame="gravmap")
    batch = make_batch(b=3, seed=2)
    gravmap = batch[K.GRAVMAP]
    gravmap[1, 17, 3] = -1.0  # the lowest cost of map 1
    anchor = gravmap_anchor(gravmap)
    assert torch.equal(anchor[1], gravmap[1, 17, :3])
    assert torch.equal(anchor[0], gravmap[0, gravmap[0, :, 3].argmin(), :3])
    xyz = batch[K.ACTION_POSITION][:3]
    encoded = policy.encode_action_position(xyz, anchor)
    assert torch.allclose(encoded, (xyz - anchor) / policy.config.offset_scale)
    assert torch.allclose(policy.decode_action_position(encoded, anchor), xyz, atol=1e-6)
    workspace = policy_for("gravmad")
    assert torch.allclose(workspace.decode_action_position(workspace.encode_action_position(xyz, None), None), xyz,
                          atol=1e-6)


def test_target_frame_positions_round_trip_around_the_gravmap_target():
    policy = policy_for("gravmad", position_frame="target")
    batch = make_batch(b=3, seed=2)
    anchor = policy.position_anchor(batch)
    assert torch.equal(anchor, batch[K.GRAVMAP_TARGET])
    xyz = batch[K.ACTION_POSITION][:3]
    encoded = policy.encode_action_position(xyz, anchor)
    assert torch.allclose(encoded, (xyz - anchor) / policy.config.offset_scale)
    assert torch.allclose(policy.decode_action_position(encoded, anchor), xyz, atol=1e-6)
    assert policy_for("wo_gravmap", position_frame="target").position_anchor(batch) is batch[K.GRAVMAP_TARGET]
    with pytest.raises(ValueError, match="needs a sub-goal"):
        preset("3d_diffuser_actor", position_frame="target")


@pytest.mark.parametrize("frame", ["gravmap", "target"])
def test_anchored_frames_train_and_overfit(frame):
    policy = policy_for("gravmad", position_frame=frame, diffusion_steps=50, contrastive_negatives=1)
    batch = make_batch(b=2, seed=1)
    gravmap = batch[K.GRAVMAP]
    gravmap[:, 0, :3] = batch[K.ACTION_POSITION] + torch.tensor([0.05, -0.03, 0.02])  # the anchor, near the target
    gravmap[:, 0, 3] = -1.0
    batch[K.GRAVMAP_TARGET] = gravmap[:, 0, :3] + torch.tensor([0.004, -0.003, 0.002])
    opt = torch.optim.AdamW(policy.parameters(), lr=2e-3)
    for _ in range(150):
        loss, terms = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert torch.isfinite(loss) and "contrastive" in terms
    policy.eval()
    out = policy.predict_action(batch, steps=50, generator=torch.Generator().manual_seed(0))
    assert float((out["position"] - batch[K.ACTION_POSITION]).norm(dim=-1).max()) < 0.03


@pytest.mark.parametrize("name", ["3d_diffuser_actor", "wo_gravmap", "wo_cost_map"])
def test_gravmap_frame_needs_a_cost_map(name):
    with pytest.raises(ValueError, match="lowest-cost point"):
        preset(name, position_frame="gravmap")


def test_the_action_query_alone_reads_the_self_attention_as_the_whole_sequence_does():
    from gravmad_core.model.layers import Block, Rotary3D

    torch.manual_seed(0)
    block, rotary = Block(60, 2), Rotary3D(30)
    for p in block.parameters():  # FiLM starts as the identity: make it count
        torch.nn.init.normal_(p, std=0.1)
    x, cond = torch.randn(2, 9, 60), torch.randn(2, 60)
    rot = rotary(torch.rand(2, 9, 3) * 2 - 1)
    full = block(x, None, cond, x_rot=rot, context_rot=rot)
    torch.testing.assert_close(block.self_attend_first(x, cond, 1, rot), full[:, :1])
    torch.testing.assert_close(block.self_attend_first(x, cond, 4, rot), full[:, :4])
