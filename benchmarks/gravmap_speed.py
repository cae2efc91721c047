"""GravMap: the fast generator against the literal reference on random scenes and sub-goals:
agreement, time per map, peak memory; the literal and the default sampling side by side.

    .venv/bin/python benchmarks/gravmap_speed.py --cases 100

Scenes: front-camera point clouds (256x256) of the 8 tasks' scenes over variations and seeds.
Sub-goals: half near a task object (+- 5 cm), half uniform in the workspace. Agreement is
measured with training offsets (the same offsets for both); coverage and distances without
(inference). Writes benchmarks/results/gravmap_speed.{json,md} and docs/gravmap_sampling.png.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.geometry.workspace import WORKSPACE
from gravmad_core.gravmap import GravMapConfig, GravMapGenerator, reference_gravmap
from gravmad_core.gravmap.config import target_voxel, voxel_size, voxel_to_world, world_to_voxel
from gravmad_core.gravmap.sampling import coarse_voxels, farthest_point_order, order_length
from sim_bridge.tasks import CORE_TASKS, TASKS, make_task
from sim_bridge.world.world import World

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
SAMPLINGS = ("literal", "subgoal")


def cases(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, float, float, str]]:
    """n (points, g_pos, g_open, initial_open, label) from rendered task scenes."""
    rng = np.random.default_rng(seed)
    world = World(("front",), 256)
    out = []
    try:
        for k in range(n):
            task = CORE_TASKS[k % len(CORE_TASKS)]
            t = make_task(task, world, int(rng.integers(0, TASKS[task].variation_count)), int(rng.integers(0, 10_000)))
            points = world.render()["front"].points().reshape(-1, 3)
            if k % 2 == 0:
                obj = t.objects()[int(rng.integers(0, len(t.objects())))]
                goal = np.clip(np.array(obj.position) + rng.uniform(-0.05, 0.05, 3), WORKSPACE.lower, WORKSPACE.upper)
            else:
                goal = rng.uniform(WORKSPACE.lower, WORKSPACE.upper)
            g_open = float(rng.integers(0, 2))
            out.append((points, goal, g_open, 1.0 - g_open, task))
    finally:
        world.close()
    return out


def _peak_mb(fn) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5, help="fast-path calls per map (median taken)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    start = time.perf_counter()
    data = cases(args.cases, args.seed)
    result: dict = {"samplings": {}}
    for sampling in SAMPLINGS:
        cfg = GravMapConfig(sampling=sampling)
        gen = GravMapGenerator(cfg)
        ref_s, prep_s, fast_s, errors, mismatched = [], [], [], [], 0
        coverage, region_points, lowest_cm = 0, [], []
        for k, (points, goal, g_open, g_init, _) in enumerate(data):
            t0 = time.perf_counter()
            ref = reference_gravmap(points, goal, g_open, g_init, cfg, rng=np.random.default_rng(k))
            ref_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            field = gen.prepare(points)
            prep_s.append(time.perf_counter() - t0)
            calls = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                fast = gen.generate(field, goal, g_open, g_init, rng=np.random.default_rng(k))
                calls.append(time.perf_counter() - t0)
            fast_s.append(statistics.median(calls))
            errors.append(float(np.abs(fast[:, 3] - ref[:, 3]).max()))
            mismatched += int(not (np.array_equal(fast[:, :3], ref[:, :3]) and np.array_equal(fast[:, 4], ref[:, 4])))
            # Inference mode (no offsets): does the map show the sub-goal?
            gm = gen.generate(field, goal, g_open, g_init)
            target = target_voxel(goal, WORKSPACE, cfg, None)
            d = np.linalg.norm(world_to_voxel(gm[:, :3], WORKSPACE, cfg) - target, axis=1)
            inside = int((d <= cfg.radius).sum())
            coverage += int(inside > 0)
            region_points.append(inside)
            lowest_cm.append(100 * float(np.linalg.norm(gm[np.argmin(gm[:, 3]), :3] - goal)))
        points, goal, g_open, g_init, _ = data[0]
        field = gen.prepare(points)
        result["samplings"][sampling] = {
            "reference_ms": {"median": 1e3 * statistics.median(ref_s), "mean": 1e3 * statistics.mean(ref_s)},
            "prepare_ms": {"median": 1e3 * statistics.median(prep_s), "mean": 1e3 * statistics.mean(prep_s)},
            "fast_ms": {"median": 1e3 * statistics.median(fast_s), "mean": 1e3 * statistics.mean(fast_s),
                        "p95": 1e3 * float(np.percentile(fast_s, 95))},
            "speedup_per_map": statistics.median(ref_s) / statistics.median(fast_s),
            "speedup_with_prepare": statistics.median(ref_s) / (statistics.median(fast_s) + statistics.median(prep_s)),
            "max_abs_cost_error": max(errors), "maps_with_other_points_or_gripper": mismatched,
            "peak_mb": {
                "reference": _peak_mb(lambda: reference_gravmap(points, goal, g_open, g_init, cfg)),
                "prepare": _peak_mb(lambda: gen.prepare(points)),
                "fast_generate": _peak_mb(lambda: gen.generate(field, goal, g_open, g_init)),
            },
            "maps_with_a_point_in_the_gripper_region": f"{coverage}/{len(data)}",
            "points_in_the_gripper_region_mean": float(np.mean(region_points)),
            "lowest_cost_point_to_subgoal_cm": {"median": float(np.median(lowest_cm)), "mean": float(np.mean(lowest_cm)),
                                                "max": float(np.max(lowest_cm))},
        }
        print(sampling, json.dumps(result["samplings"][sampling], indent=1))
    grid = coarse_voxels(GravMapConfig())
    n = order_length(GravMapConfig())
    fps = {}
    for backend in ("numpy", "torch"):
        t0 = time.perf_counter()
        farthest_point_order(grid, n, backend=backend)
        fps[backend] = 1e3 * (time.perf_counter() - t0)
    result["fps_ms"] = {"points": n, "of": len(grid), **fps}
    command = f"benchmarks/gravmap_speed.py --cases {args.cases} --repeats {args.repeats} --seed {args.seed}"
    machine = f"{platform.machine()}, shared 2-core development machine (other processes were running)"
    result.update(command=command, machine=machine, cases=len(data), wall_s=round(time.perf_counter() - start, 1))
    atomic_write_bytes(RESULTS / "gravmap_speed.json", json.dumps(result, indent=1).encode())
    _write_md(result)
    _figure(data[0], ROOT / "docs" / "gravmap_sampling.png")
    print(f"wrote {RESULTS / 'gravmap_speed.md'}")


def _write_md(r: dict) -> None:
    lit, sub = r["samplings"]["literal"], r["samplings"]["subgoal"]
    def ms(key: str, digits: int, stats: tuple[str, ...] = ("median", "mean")):
        return lambda s: " / ".join(f"{s[key][q]:.{digits}f}" for q in stats)

    rows = [
        ("reference (Algorithm 1 at 100^3), ms per map, median / mean", ms("reference_ms", 0)),
        ("fast: prepare the scene (once per observation), ms, median / mean", ms("prepare_ms", 1)),
        ("fast: one map from a prepared scene, ms, median / mean / p95", ms("fast_ms", 2, ("median", "mean", "p95"))),
        ("speed-up per map (reference / fast)", lambda s: f"{s['speedup_per_map']:.0f}x"),
        ("speed-up including the scene preparation", lambda s: f"{s['speedup_with_prepare']:.0f}x"),
        ("agreement: max abs cost difference over all maps", lambda s: f"{s['max_abs_cost_error']:.1e}"),
        ("agreement: maps with other points or gripper values", lambda s: str(s["maps_with_other_points_or_gripper"])),
        ("peak memory, MB: reference / prepare / one fast map",
         lambda s: " / ".join(f"{s['peak_mb'][q]:.2f}" for q in ("reference", "prepare", "fast_generate"))),
        ("maps with any point in the 3-voxel gripper region", lambda s: s["maps_with_a_point_in_the_gripper_region"]),
        ("points in the gripper region, mean", lambda s: f"{s['points_in_the_gripper_region_mean']:.1f}"),
        ("lowest-cost point to the sub-goal, cm, median / mean / max",
         ms("lowest_cost_point_to_subgoal_cm", 1, ("median", "mean", "max"))),
    ]
    fps = r["fps_ms"]
    lines = [
        "# GravMap generator: fast path vs the literal reference", "",
        f"`{r['command']}` on {r['machine']}; {r['cases']} random scenes and sub-goals, {r['wall_s']} s in all. "
        "Reference and fast path timed in the same run, one after the other on each case.", "",
        "| | literal sampling (Algorithm 1 as written) | default sampling (sub-goal region kept) |", "|---|---|---|",
        *[f"| {name} | {fn(lit)} | {fn(sub)} |" for name, fn in rows], "",
        f"Farthest point sampling of {fps['points']} of the {fps['of']} downsampled voxels: numpy {fps['numpy']:.0f} ms, "
        f"torch (CPU) {fps['torch']:.0f} ms. The fast path computes it once per grid (its points do not depend on the map).",
        "", "Agreement: the same points and gripper values in every map; costs within the maximum shown (the fast "
        "path interpolates the smoothed avoidance map off the downsampled grid and takes the normalisation's extremes "
        "over the kept voxels, the target and the corners). Peak memory by tracemalloc (numpy allocations) for one "
        "call. Per-map times exclude the scene preparation, done once per observation (and cached with the dataset).",
        "",
        "![literal vs default sampling](../../docs/gravmap_sampling.png)",
    ]
    atomic_write_bytes(RESULTS / "gravmap_speed.md", ("\n".join(lines) + "\n").encode())


def _figure(case, out: Path) -> None:
    """The two samplings of one map near its sub-goal, side by side."""
    from gravmad_core.viz.figures import empty_figure, save_png

    points, goal, g_open, g_init, task = case
    fig = empty_figure(figsize=(11, 5))
    for n, sampling in enumerate(SAMPLINGS):
        cfg = GravMapConfig(sampling=sampling)
        gen = GravMapGenerator(cfg)
        gm = gen.generate(gen.prepare(points), goal, g_open, g_init)
        near = gm[np.all(np.abs(gm[:, :3] - goal) < 0.12, axis=1)]
        ax = fig.add_subplot(1, 2, n + 1, projection="3d")
        sc = ax.scatter(*near[:, :3].T, c=near[:, 3], cmap="coolwarm", vmin=0, vmax=0.2, s=14)
        ax.scatter(*goal, marker="x", c="black", s=80)
        region = voxel_to_world(target_voxel(goal, WORKSPACE, cfg, None), WORKSPACE, cfg)
        inside = int((np.linalg.norm(gm[:, :3] - region, axis=1) <= cfg.radius * voxel_size(WORKSPACE, cfg)[0] + 1e-6).sum())
        lowest = 100 * np.linalg.norm(gm[np.argmin(gm[:, 3]), :3] - goal)
        ax.set_title(f"{sampling}: {len(near)} of {len(gm)} points within 12 cm,\n{inside} in the gripper region, "
                     f"lowest cost {lowest:.1f} cm from the sub-goal (x)", fontsize=8)
        for axis, setter in zip("xyz", (ax.set_xlim, ax.set_ylim, ax.set_zlim)):
            c = goal["xyz".index(axis)]
            setter(c - 0.12, c + 0.12)
        fig.colorbar(sc, ax=ax, shrink=0.6, label="cost")
    fig.suptitle(f"One GravMap ({task} scene), the points within 12 cm of the sub-goal", fontsize=9)
    save_png(fig, out)


if __name__ == "__main__":
    main()
