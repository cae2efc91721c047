"""The GravMap generator: the fast path agrees with the literal reference; the variants;
training offsets; bad input; invariants (hypothesis)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gravmad_core.geometry.workspace import WORKSPACE, WorkspaceBounds
from gravmad_core.gravmap import GravMapConfig, GravMapError, GravMapGenerator, reference_gravmap
from gravmad_core.gravmap.config import ball_offsets, target_voxel, voxel_to_world, world_to_voxel
from gravmad_core.gravmap.sampling import coarse_voxels, farthest_point_order, grid_fps_order, order_length
from sim_bridge.tasks import make_task
from sim_bridge.world.world import World

LITERAL = GravMapConfig(sampling="literal")
DEFAULT = GravMapConfig()


@pytest.fixture(scope="module")
def scenes():
    """Front-camera point clouds (N, 3) of three task scenes, base frame."""
    world = World(("front",), 96)
    out = []
    try:
        for task, variation in (("meat_off_grill", 0), ("open_drawer", 2), ("push_buttons", 45)):
            make_task(task, world, variation, 3)
            out.append(world.render()["front"].points().reshape(-1, 3))
    finally:
        world.close()
    return out


@pytest.mark.parametrize("cfg", [LITERAL, DEFAULT], ids=["literal", "subgoal"])
def test_fast_path_agrees_with_the_reference(scenes, cfg):
    gen = GravMapGenerator(cfg)
    rng = np.random.default_rng(7)
    for n, points in enumerate(scenes):
        field = gen.prepare(points)
        goal = rng.uniform([0.3, -0.3, 0.02], [0.7, 0.3, 0.4])
        g_open, g_init = float(n % 2), float(1 - n % 2)
        ref = reference_gravmap(points, goal, g_open, g_init, cfg, rng=np.random.default_rng(n))
        fast = gen.generate(field, goal, g_open, g_init, rng=np.random.default_rng(n))
        np.testing.assert_array_equal(fast[:, :3], ref[:, :3])  # the same points
        np.testing.assert_array_equal(fast[:, 4], ref[:, 4])  # the same gripper values
        np.testing.assert_allclose(fast[:, 3], ref[:, 3], atol=1e-3)  # cost within 1e-3


def test_grid_fps_order_is_the_literal_fps_in_both_backends():
    grid = coarse_voxels(LITERAL)
    n = order_length(DEFAULT)
    cached = grid_fps_order(DEFAULT)
    np.testing.assert_array_equal(cached, farthest_point_order(grid, n, backend="numpy"))
    np.testing.assert_array_equal(cached[:200], farthest_point_order(grid, 200, backend="torch"))
    assert cached[0] == 0 and len(np.unique(cached)) == n


def test_literal_sampling_misses_the_gripper_region_and_the_default_keeps_it(scenes):
    field_lit, field_def = GravMapGenerator(LITERAL).prepare(scenes[0]), GravMapGenerator(DEFAULT).prepare(scenes[0])
    goal = np.array([0.55, 0.1, 0.12])
    lit = GravMapGenerator(LITERAL).generate(field_lit, goal, 0.0, 1.0)
    dft = GravMapGenerator(DEFAULT).generate(field_def, goal, 0.0, 1.0)
    other = GravMapGenerator(LITERAL).generate(field_lit, np.array([0.3, -0.2, 0.5]), 0.0, 1.0)
    np.testing.assert_array_equal(lit[:, :3], other[:, :3])  # literal: the same FPS points for every map
    assert (lit[:, 4] == 0).sum() == 0  # none of them inside the 3-voxel gripper region here
    region = voxel_to_world(world_to_voxel(goal, WORKSPACE, DEFAULT) + ball_offsets(DEFAULT.radius), WORKSPACE, DEFAULT)
    assert (dft[:, 4] == 0).sum() == len(region) == 123
    np.testing.assert_allclose(dft[: len(region), :3], region, atol=1e-6)
    assert dft.shape == lit.shape == (1024, 5)


def test_ablation_variants(scenes):
    goal = np.array([0.5, 0.0, 0.2])
    maps = {}
    for variant in ("full", "no_cost", "no_gripper"):
        gen = GravMapGenerator(replace(DEFAULT, maps=variant))
        maps[variant] = gen.generate(gen.prepare(scenes[1]), goal, 0.0, 1.0)
    full, no_cost, no_grip = maps["full"], maps["no_cost"], maps["no_gripper"]
    np.testing.assert_array_equal(no_cost[:, 3], 0.0)
    np.testing.assert_array_equal(no_cost[:, 4], np.where(full[:, 4] == 0, -1.0, 1.0))  # closed -> -1
    np.testing.assert_array_equal(no_grip[:, 4], 0.0)
    np.testing.assert_array_equal(no_grip[:, 3], full[:, 3])
    assert set(np.unique(full[:, 4])) == {0.0, 1.0}


def test_offsets_only_with_an_rng_and_within_range():
    goal = np.array([0.4, 0.05, 0.3])
    base = world_to_voxel(goal, WORKSPACE, DEFAULT)
    np.testing.assert_array_equal(target_voxel(goal, WORKSPACE, DEFAULT, None), base)
    rng = np.random.default_rng(0)
    offsets = np.array([target_voxel(goal, WORKSPACE, DEFAULT, rng) - base for _ in range(400)])
    assert offsets.min() == -3 and offsets.max() == 3 and len(np.unique(offsets)) == 7
    corner = target_voxel(np.array(WORKSPACE.upper), WORKSPACE, DEFAULT, np.random.default_rng(1))
    assert np.all(corner <= DEFAULT.map_size - 1)  # offsets are clamped to the grid


def test_bad_input_gives_a_clear_error(scenes):
    gen = GravMapGenerator(DEFAULT)
    field = gen.prepare(scenes[0])
    for goal, match in ((np.array([1.2, 0.0, 0.2]), "outside the workspace"), (np.array([0.5, np.nan, 0.2]), "not finite"),
                        (np.array([0.5, 0.0, np.inf]), "not finite"), (np.array([0.5, 0.0]), r"\(3,\)")):
        with pytest.raises(GravMapError, match=match):
            gen.generate(field, goal, 0.0, 1.0)
    with pytest.raises(GravMapError, match="g_open"):
        gen.generate(field, np.array([0.5, 0.0, 0.2]), 2.0, 1.0)
    with pytest.raises(GravMapError, match="initial openness"):
        gen.generate(field, np.array([0.5, 0.0, 0.2]), 1.0, np.nan)
    for cloud in (np.empty((0, 3)), np.full((10, 3), np.nan), np.full((10, 3), 5.0)):
        with pytest.raises(GravMapError, match="no finite point inside the workspace"):
            gen.prepare(cloud)
    with pytest.raises(GravMapError, match=r"\(N, 3\)"):
        gen.prepare(np.zeros((10, 2)))
    small = GravMapGenerator(replace(DEFAULT, map_size=40, num_points=512))
    with pytest.raises(GravMapError, match="another grid"):
        small.generate(field, np.array([0.5, 0.0, 0.2]), 0.0, 1.0)
    with pytest.raises(ValueError, match="num_points"):
        GravMapConfig(num_points=100)  # fewer than the gripper region's 123 voxels


def test_per_task_bounds_place_the_grid():
    bounds = WorkspaceBounds((0.2, -0.3, 0.0), (0.8, 0.3, 0.6))
    gen = GravMapGenerator(DEFAULT, bounds)
    plane = np.column_stack([np.random.default_rng(0).uniform(0.2, 0.8, (2000, 2)) - [0, 0.5], np.zeros(2000)])
    gm = gen.generate(gen.prepare(plane), np.array([0.5, 0.0, 0.3]), 1.0, 0.0)
    assert np.all(gm[:, :3] >= np.array(bounds.lower) - 1e-6) and np.all(gm[:, :3] <= np.array(bounds.upper) + 1e-6)
    with pytest.raises(GravMapError, match="outside"):
        gen.generate(gen.prepare(plane), np.array([0.9, 0.0, 0.3]), 1.0, 0.0)


_GEN = GravMapGenerator(DEFAULT)
_LIT = GravMapGenerator(LITERAL)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    goal=st.tuples(st.floats(0.0, 1.0), st.floats(-0.5, 0.5), st.floats(-0.02, 0.98)),
    table_z=st.floats(-0.02, 0.3),
    clutter=st.integers(0, 3000),
    g_open=st.sampled_from([0.0, 1.0]),
    seed=st.integers(0, 2**16),
    train=st.booleans(),
)
def test_generator_invariants(goal, table_z, clutter, g_open, seed, train):
    rng = np.random.default_rng(seed)
    xy = rng.uniform([0.0, -0.5], [1.0, 0.5], (3000, 2))
    points = np.vstack([np.column_stack([xy, np.full(3000, table_z)]),
                        rng.uniform(WORKSPACE.lower, WORKSPACE.upper, (clutter, 3))])
    goal, g_init = np.array(goal), 1.0 - g_open
    field = _GEN.prepare(points)
    target = target_voxel(goal, WORKSPACE, DEFAULT, np.random.default_rng(seed) if train else None)
    gm = _GEN.generate(field, goal, g_open, g_init, np.random.default_rng(seed) if train else None)
    assert gm.shape == (1024, 5) and gm.dtype == np.float32 and np.all(np.isfinite(gm))
    assert gm[:, 3].min() >= 0.0 and gm[:, 3].max() <= 1.0
    # Gripper region: g_open exactly within beta_r voxels of the (offset) target, the initial openness elsewhere.
    d = np.linalg.norm(world_to_voxel(gm[:, :3], WORKSPACE, DEFAULT) - target, axis=1)
    np.testing.assert_array_equal(gm[:, 4], np.where(d <= DEFAULT.radius, g_open, g_init))
    # The minimum is at the target voxel, and it is the map's minimum (cost 0).
    lowest = int(np.argmin(gm[:, 3]))
    assert d[lowest] == 0 and gm[lowest, 3] < 1e-6
    lit = _LIT.generate(_LIT.prepare(points), goal, g_open, g_init)
    assert lit[:, 3].min() >= 0.0 and lit[:, 3].max() <= 1.0


def test_same_input_same_map(scenes):
    gen = GravMapGenerator(DEFAULT)
    field = gen.prepare(scenes[2])
    a = gen.generate(field, np.array([0.5, 0.1, 0.1]), 1.0, 0.0, np.random.default_rng(3))
    b = gen.generate(gen.prepare(scenes[2]), np.array([0.5, 0.1, 0.1]), 1.0, 0.0, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
