"""Parallel demo collection into a recording folder: only successful demos are kept.

The attempts run in this process, in local worker processes or on a Ray cluster (workers.py); each
kept demo comes back encoded and this process writes it. A recording killed part-way leaves whole
episodes only (each is written atomically) and no dataset.json; `resume` finishes it: the request
(in `.request.json`) must be the same, and the candidates after the last kept episode's are recorded,
so the folder ends as an uninterrupted recording would have.
"""

from __future__ import annotations

import json
import os
import resource
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from gravmad_core.data.episodes import (
    FORMAT_VERSION, EpisodeReader, encode_episode, episode_path, episode_paths, exclusive_folder,
)
from gravmad_core.fileio import atomic_write_bytes, remove_temp_files

from .expert import ExpertRunner
from .recording import record_episode
from .tasks import task_class
from .workers import WorkerError, connect_ray, worker_results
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
    workers: int = 1  # local processes
    ray_address: str | None = None  # record on this Ray cluster instead ('auto', 'host:port', 'ray://...')
    max_attempts: int = 0  # 0 = 2 * episodes + 10
    resume: bool = False  # finish the interrupted recording of the same request in `out`


@dataclass
class CollectReport:
    kept: int = 0
    failed: int = 0
    kept_before: int = 0  # of `kept`, those an interrupted run had recorded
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


def _attempt(job: tuple[str, int, int]) -> tuple[bytes | None, str, float]:
    """Record one candidate (task, variation, seed).

    Returns (the encoded episode or None, why it failed, this process's peak RSS in MB).
    """
    world, runner = _worker
    episode, why = record_episode(world, runner, *job)
    data = None if episode is None else encode_episode(episode)
    return data, why, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _attempts(cfg: CollectConfig) -> int:
    return cfg.max_attempts or 2 * cfg.episodes + 10


def _candidate(cfg: CollectConfig, variations: Sequence[int], k: int) -> tuple[int, int]:
    """(variation, seed) of candidate k: the variations in turn, seeds counting up."""
    return variations[k % len(variations)], cfg.seed_start + k // len(variations)


def _candidates(cfg: CollectConfig, variations: Sequence[int], start: int) -> Iterator[tuple[str, int, int]]:
    for k in range(start, _attempts(cfg)):
        yield cfg.task, *_candidate(cfg, variations, k)


def _request(cfg: CollectConfig, variations: Sequence[int]) -> dict:
    """What decides a recording's contents (not the number of workers)."""
    return {"task": cfg.task, "episodes": cfg.episodes, "variations": list(variations),
            "seed_start": cfg.seed_start, "cameras": list(cfg.cameras), "image_size": cfg.image_size,
            "attempts": _attempts(cfg)}


def _differences(recorded: dict, request: dict, keys: Iterable[str]) -> list[str]:
    return sorted(k for k in keys if recorded.get(k) != request[k])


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
    if cfg.ray_address is not None and cfg.workers != 1:
        raise CollectionError("on a Ray cluster its CPUs decide the workers: no --workers with --ray-address")
    return variations


def collect(cfg: CollectConfig) -> CollectReport:
    """Record cfg.episodes successful demos into cfg.out (an empty or new folder, or with
    cfg.resume the folder of an interrupted recording of the same request)."""
    variations = validate(cfg)
    if cfg.ray_address is not None:
        try:
            connect_ray(cfg.ray_address)  # before the folder: an unreachable cluster leaves nothing behind
        except WorkerError as e:
            raise CollectionError(str(e)) from None
    try:
        cfg.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CollectionError(f"cannot create {cfg.out}: {e.strerror}") from None
    if not os.access(cfg.out, os.W_OK | os.X_OK):
        raise CollectionError(f"{cfg.out} is not writable")
    with exclusive_folder(cfg.out):
        report, start, what = _starting_point(cfg, variations)
        removed = remove_temp_files(cfg.out)
        if removed:
            what += f"; removed the temporary files {removed} of an interrupted write"
        print(what, flush=True)
        if report.kept < cfg.episodes:
            _collect_into(cfg, variations, start, report)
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


def _starting_point(cfg: CollectConfig, variations: Sequence[int]) -> tuple[CollectReport, int, str]:
    """Where recording into cfg.out starts: (the report so far, the next candidate, a line that
    says whether it resumes or starts clean). Refuses a folder it must not add to."""
    request = _request(cfg, variations)
    manifest_path, request_path = cfg.out / "dataset.json", cfg.out / ".request.json"
    paths = episode_paths(cfg.out)
    if manifest_path.exists():
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise CollectionError(f"{manifest_path}: unreadable ({e})") from None
        if not cfg.resume:
            raise CollectionError(f"{cfg.out} already holds episodes (a complete recording of "
                                  f"{manifest.get('episodes')} demos); record into an empty folder")
        differ = _differences(manifest, request, set(request) - {"attempts"})  # dataset.json omits it
        if differ:
            raise CollectionError(f"{cfg.out} holds a complete recording of another request (differs in {differ})")
        report = CollectReport(kept=len(paths), failed=manifest.get("failed_attempts", 0), kept_before=len(paths))
        return report, 0, f"nothing to record: {cfg.out} already holds the complete recording ({len(paths)} demos)"
    if not paths:
        atomic_write_bytes(request_path, json.dumps(request, indent=2).encode())
        return CollectReport(), 0, f"starting clean in {cfg.out}" + (" (nothing to resume)" if cfg.resume else "")
    if not cfg.resume:
        raise CollectionError(f"{cfg.out} already holds episodes of an interrupted recording ({len(paths)} of "
                              f"{cfg.episodes}, no dataset.json): --resume finishes it; or record into an empty folder")
    try:
        recorded = json.loads(request_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise CollectionError(f"{cfg.out}: cannot tell which request recorded its episodes ({e})") from None
    differ = _differences(recorded, request, request)
    if differ:
        raise CollectionError(f"{cfg.out} holds an interrupted recording of another request (differs in {differ})")
    # Each kept episode is the next successful candidate: find its index, the next starts after.
    k = 0
    for i, path in enumerate(paths):
        if path != episode_path(cfg.out, i):
            raise CollectionError(f"{cfg.out}: episode files are not numbered 0..{len(paths) - 1} ({path.name})")
        with EpisodeReader(path) as r:
            found = r.meta["task"], (r.meta["variation"], r.meta["seed"])
        while k < request["attempts"] and (cfg.task, _candidate(cfg, variations, k)) != found:
            k += 1
        if k == request["attempts"]:
            raise CollectionError(f"{path}: {found} is not a candidate of this request after the previous episode")
        k += 1
    report = CollectReport(kept=len(paths), failed=k - len(paths), kept_before=len(paths))
    return report, k, (f"resuming {cfg.out}: {report.kept} of {cfg.episodes} demos already recorded "
                       f"({k} candidates tried); recording the rest")


def _collect_into(cfg: CollectConfig, variations: Sequence[int], start: int, report: CollectReport) -> None:
    jobs = _candidates(cfg, variations, start)
    bar = tqdm(total=cfg.episodes, initial=report.kept, desc=f"collect {cfg.task}", unit="demo", dynamic_ncols=True)
    try:
        with worker_results(_attempt, jobs, _init_worker, (cfg.cameras, cfg.image_size), _close_worker,
                            cfg.workers, cfg.ray_address) as results:
            for data, why, rss_mb in results:
                report.peak_rss_mb = max(report.peak_rss_mb, rss_mb)
                if data is None:
                    report.failed += 1
                    report.failures.append(why)
                else:
                    atomic_write_bytes(episode_path(cfg.out, report.kept), data)
                    report.kept += 1
                    bar.update()
                bar.set_postfix(failed=report.failed)
                if report.kept == cfg.episodes:
                    break
    except WorkerError as e:
        raise CollectionError(str(e)) from None
    finally:
        bar.close()
