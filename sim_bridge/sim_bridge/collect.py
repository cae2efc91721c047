"""Parallel demo collection into a recording folder: only successful demos are kept."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import resource
import shutil
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from gravmad_core.data.episodes import (
    FORMAT_VERSION, episode_path, episode_paths, exclusive_folder, write_episode,
)
from gravmad_core.fileio import atomic_write_bytes

from .expert import ExpertRunner
from .recording import record_episode
from .tasks import task_class
from .world.world import World


class CollectionError(RuntimeError):
    """Bad collection request: reported as one line, nothing written."""


@dataclass(frozen=True)
class CollectConfig:
    task: str
    episodes: int
    out: Path
    variations: tuple[int, ...] = ()  # empty = all
    seed_start: int = 0
    cameras: tuple[str, ...] = ("front",)
    image_size: int = 256
    workers: int = 1
    max_attempts: int = 0  # 0 = 2 * episodes + 10


@dataclass
class CollectReport:
    kept: int = 0
    failed: int = 0
    failures: list[str] = field(default_factory=list)
    peak_rss_mb: float = 0.0  # the largest peak resident memory of a recording process


_worker: tuple[World, ExpertRunner] | None = None


def _init_worker(cameras: tuple[str, ...], image_size: int) -> None:
    global _worker
    _worker = (World(cameras, image_size), ExpertRunner())


def _close_worker() -> None:
    global _worker
    if _worker is not None:
        _worker[0].close()
        _worker[1].close()
        _worker = None


def _attempt(job: tuple[str, int, int, int, str]) -> tuple[str | None, str, float]:
    """Record one candidate (variation, seed) into a temporary file of the incoming folder.

    Returns (path or None, why it failed, this process's peak RSS in MB).
    """
    task, k, variation, seed, incoming = job
    world, runner = _worker
    episode, why = record_episode(world, runner, task, variation, seed)
    path = None
    if episode is not None:
        path = os.path.join(incoming, f"candidate_{k:06d}.npz")
        write_episode(path, episode)
    return path, why, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _candidates(cfg: CollectConfig, variations: Sequence[int], incoming: Path) -> Iterator[tuple]:
    attempts = cfg.max_attempts or 2 * cfg.episodes + 10
    for k in range(attempts):
        yield cfg.task, k, variations[k % len(variations)], cfg.seed_start + k // len(variations), str(incoming)


def validate(cfg: CollectConfig) -> tuple[int, ...]:
    """Check the request before anything is written; the variations to cycle through."""
    cls = task_class(cfg.task)
    variations = cfg.variations or tuple(range(cls.variation_count))
    bad = [v for v in variations if not 0 <= v < cls.variation_count]
    if bad:
        raise CollectionError(f"{cfg.task}: variation(s) {bad} out of range 0..{cls.variation_count - 1}")
    if cfg.episodes < 1:
        raise CollectionError("--episodes must be at least 1")
    if cfg.out.exists() and not cfg.out.is_dir():
        raise CollectionError(f"{cfg.out} exists and is not a folder")
    return variations


def collect(cfg: CollectConfig) -> CollectReport:
    """Record cfg.episodes successful demos into cfg.out (an empty or new folder)."""
    variations = validate(cfg)
    try:
        cfg.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CollectionError(f"cannot create {cfg.out}: {e.strerror}") from None
    if not os.access(cfg.out, os.W_OK | os.X_OK):
        raise CollectionError(f"{cfg.out} is not writable")
    with exclusive_folder(cfg.out):
        if episode_paths(cfg.out):
            raise CollectionError(f"{cfg.out} already holds episodes; record into an empty folder")
        incoming = cfg.out / ".incoming"
        shutil.rmtree(incoming, ignore_errors=True)
        incoming.mkdir()
        report = CollectReport()
        try:
            _collect_into(cfg, variations, incoming, report)
        finally:
            shutil.rmtree(incoming, ignore_errors=True)
        if report.kept < cfg.episodes:
            raise CollectionError(
                f"only {report.kept} of {cfg.episodes} demos succeeded in {report.kept + report.failed} attempts; "
                f"last failure: {report.failures[-1] if report.failures else '-'}"
            )
        manifest = {
            "format_version": FORMAT_VERSION, "task": cfg.task, "episodes": report.kept,
            "failed_attempts": report.failed, "variations": list(variations), "seed_start": cfg.seed_start,
            "cameras": list(cfg.cameras), "image_size": cfg.image_size,
        }
        atomic_write_bytes(cfg.out / "dataset.json", json.dumps(manifest, indent=2).encode())
    return report


def _collect_into(cfg: CollectConfig, variations: Sequence[int], incoming: Path, report: CollectReport) -> None:
    jobs = _candidates(cfg, variations, incoming)
    bar = tqdm(total=cfg.episodes, desc=f"collect {cfg.task}", unit="demo", dynamic_ncols=True)
    pool = None
    if cfg.workers > 1:
        pool = mp.get_context("forkserver").Pool(cfg.workers, _init_worker, (cfg.cameras, cfg.image_size))
        results = pool.imap(_attempt, jobs)
    else:
        _init_worker(cfg.cameras, cfg.image_size)
        results = map(_attempt, jobs)
    try:
        for path, why, rss_mb in results:
            report.peak_rss_mb = max(report.peak_rss_mb, rss_mb)
            if path is None:
                report.failed += 1
                report.failures.append(why)
            else:
                os.replace(path, episode_path(cfg.out, report.kept))
                report.kept += 1
                bar.update()
            bar.set_postfix(failed=report.failed)
            if report.kept == cfg.episodes:
                break
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
            pool.join()
        else:
            _close_worker()
