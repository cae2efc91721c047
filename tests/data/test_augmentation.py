"""Training augmentation: one rigid motion moves every geometric entry of a sample, so the
relations the policy learns (keypose to objects, to the GravMap's anchor) are kept."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gravmad_core.data import dataset as K
from gravmad_core.data.augmentation import Augmentation
from gravmad_core.geometry.rotations import quat_xyzw_to_rot6d


def make_sample(seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    subgoal = np.array([0.5, 0.1, 0.2], np.float32)
    grid = rng.uniform([0.2, -0.4, 0.0], [0.8, 0.4, 0.6], (200, 3)).astype(np.float32)
    grid[0] = subgoal
    gravmap = np.concatenate([grid, np.linalg.norm(grid - subgoal, axis=1, keepdims=True), np.ones((200, 1))], axis=1)
    quats = Rotation.random(3, random_state=seed).as_quat().astype(np.float32)
    quats *= np.where(quats[:, 3:] < 0, -1, 1)
    return {
        K.POINTS: rng.uniform(-0.5, 0.5, (64, 3)).astype(np.float32),
        K.PROPRIO: np.concatenate([rng.uniform(-0.5, 0.5, (2, 3)), quats[:2], np.ones((2, 1))], axis=1).astype(np.float32),
        K.ACTION_POSITION: subgoal + np.float32(0.03),
        K.ACTION_QUAT: quats[2],
        K.ACTION_ROT6D: quat_xyzw_to_rot6d(quats[2]),
        K.SUBGOAL_POSITION: subgoal,
        K.GRAVMAP: gravmap.astype(np.float32),
        K.GRAVMAP_NEGATIVES: np.stack([gravmap, gravmap]).astype(np.float32),
        K.INSTRUCTION: "push the red button",
    }


def test_one_rigid_motion_moves_scene_gravmaps_and_actions_together():
    sample = make_sample()
    before = {k: np.copy(v) if isinstance(v, np.ndarray) else v for k, v in sample.items()}
    out = Augmentation(shift_m=0.05, z_shift_m=0.02, yaw_deg=20)(sample, np.random.default_rng(3))
    assert all(np.array_equal(sample[k], before[k]) for k in before if isinstance(before[k], np.ndarray))
    assert not np.allclose(out[K.POINTS], sample[K.POINTS])
    # Distances between the keypose and every other entry are kept.
    for key in (K.POINTS, K.SUBGOAL_POSITION):
        np.testing.assert_allclose(np.linalg.norm(out[key] - out[K.ACTION_POSITION], axis=-1),
                                   np.linalg.norm(sample[key] - sample[K.ACTION_POSITION], axis=-1), atol=1e-5)
    # The GravMap's anchor (its lowest-cost point) is still the moved sub-goal; costs are unchanged.
    for maps in (out[K.GRAVMAP], *out[K.GRAVMAP_NEGATIVES]):
        np.testing.assert_allclose(maps[maps[:, 3].argmin(), :3], out[K.SUBGOAL_POSITION], atol=1e-6)
        np.testing.assert_array_equal(maps[:, 3:], sample[K.GRAVMAP][:, 3:])
    # The rotation targets agree with each other and turned about z only.
    np.testing.assert_allclose(out[K.ACTION_ROT6D], quat_xyzw_to_rot6d(out[K.ACTION_QUAT]), atol=1e-5)
    assert out[K.ACTION_QUAT][3] >= 0 and (out[K.PROPRIO][:, 6] >= 0).all()
    turn = Rotation.from_quat(out[K.ACTION_QUAT]) * Rotation.from_quat(sample[K.ACTION_QUAT]).inv()
    assert np.allclose(turn.as_rotvec()[:2], 0, atol=1e-5) and 0 < abs(turn.as_rotvec()[2]) <= np.deg2rad(20) + 1e-6
    assert out[K.INSTRUCTION] == sample[K.INSTRUCTION]


def test_proprio_noise_moves_only_the_proprio_position():
    sample = make_sample()
    out = Augmentation(proprio_noise_m=0.02)(sample, np.random.default_rng(0))
    assert 0 < np.abs(out[K.PROPRIO][:, :3] - sample[K.PROPRIO][:, :3]).max() < 0.15
    np.testing.assert_array_equal(out[K.PROPRIO][:, 3:], sample[K.PROPRIO][:, 3:])
    for key in (K.POINTS, K.ACTION_POSITION, K.ACTION_ROT6D, K.GRAVMAP):
        np.testing.assert_allclose(out[key], sample[key], atol=1e-6)


def test_no_augmentation_is_the_identity_and_bad_values_are_refused():
    assert not Augmentation().active
    sample = make_sample()
    out = Augmentation()(sample, np.random.default_rng(0))
    for key in (K.POINTS, K.PROPRIO, K.ACTION_POSITION, K.ACTION_QUAT, K.GRAVMAP):
        np.testing.assert_allclose(out[key], sample[key], atol=1e-6)
    for bad in ({"shift_m": -0.1}, {"yaw_deg": float("nan")}, {"proprio_noise_m": float("inf")}):
        with pytest.raises(ValueError, match="augmentation"):
            Augmentation(**bad)
