"""Rotation conventions, in one place.

Quaternions are xyzw everywhere in this project (PyBullet's and scipy's order). The
network's rotation is the 6D form of Zhou et al. (2019): the first two columns of the
rotation matrix, concatenated as (c1, c2). Conversions between quaternions and matrices
go through scipy; the 6D form works on torch tensors so it can sit inside a model.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation


def quat_xyzw_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 3, 3)."""
    q = np.asarray(quat, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat_xyzw(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) xyzw with w >= 0 (one sign for each rotation)."""
    m = np.asarray(matrix, dtype=np.float64)
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    q *= np.where(q[:, 3:] < 0, -1.0, 1.0)
    return q.reshape(*m.shape[:-2], 4)


def matrix_to_rot6d(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns."""
    return torch.cat([matrix[..., :, 0], matrix[..., :, 1]], dim=-1)


def rot6d_to_matrix(rot6d: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt; any 6 numbers with independent halves map to a rotation."""
    a1, a2 = rot6d[..., :3], rot6d[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def quat_xyzw_to_rot6d(quat: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 6) float32."""
    return matrix_to_rot6d(torch.as_tensor(quat_xyzw_to_matrix(quat))).numpy().astype(np.float32)


def rot6d_to_quat_xyzw(rot6d: torch.Tensor | np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 4) xyzw."""
    matrix = rot6d_to_matrix(torch.as_tensor(rot6d, dtype=torch.float64))
    return matrix_to_quat_xyzw(matrix.numpy())
