"""`gravmad viz keyposes|gravmap|rerun`: PNGs and Rerun recordings from recorded episodes, one-line
errors on bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gravmad_core.cli import main
from gravmad_core.data.episodes import write_episode
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.world.world import World

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory):
    world, runner = World(("front",), 48), ExpertRunner()
    try:
        episode, why = record_episode(world, runner, "push_buttons", 25, 1)  # two presses
    finally:
        world.close()
        runner.close()
    assert episode is not None, why
    path = tmp_path_factory.mktemp("viz") / "episode_00000.npz"
    write_episode(path, episode)
    return path, episode


def test_viz_rerun_writes_a_recording_that_rerun_reads(episode_file, tmp_path):
    path, episode = episode_file
    main(["viz", "rerun", str(path), "--out", str(tmp_path / "episode.rrd")])
    assert [p.name for p in tmp_path.iterdir()] == ["episode.rrd"]  # no temporary left
    rerun = str(Path(sys.executable).parent / "rerun")
    subprocess.run([rerun, "rrd", "verify", str(tmp_path / "episode.rrd")], check=True, capture_output=True, timeout=120)
    chunks = subprocess.run([rerun, "rrd", "print", str(tmp_path / "episode.rrd")], check=True, capture_output=True,
                            text=True, timeout=120).stdout
    for entity, component in (("/world/front/rgb", "Image:buffer"), ("/world/front/depth", "DepthImage:buffer"),
                              ("/world/front", "Pinhole:image_from_camera"), ("/world/keyposes", "Points3D:labels"),
                              ("/world/path", "LineStrips3D:strips"), ("/world/hand", "Transform3D:translation"),
                              ("/outcome", "TextLog:text")):
        assert any(f" - {entity} - " in line and component in line for line in chunks.splitlines()), (entity, component)


def test_viz_keyposes_and_gravmap_write_pngs(episode_file, tmp_path, capsys):
    path, _ = episode_file
    main(["viz", "keyposes", str(path), "--out", str(tmp_path / "k.png")])
    main(["viz", "gravmap", str(path), "--keyframe", "1", "--out", str(tmp_path / "g.png")])
    for name in ("k.png", "g.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000
    assert "wrote" in capsys.readouterr().out


def _error(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


def test_bad_input_is_one_line_and_exit_2(episode_file, tmp_path, capsys):
    path, episode = episode_file
    assert "gravmad: error:" in _error(["viz", "keyposes", str(tmp_path / "missing.npz")], capsys)
    err = _error(["viz", "gravmap", str(path), "--keyframe", "99", "--out", str(tmp_path / "g.png")], capsys)
    assert "keyframe 99 out of range" in err
    # The same episode without its touch data: sub-goals cannot be found.
    arrays = {k: v for k, v in episode.arrays().items() if k != "low_dim.touch_force"}
    no_touch = tmp_path / "episode_00001.npz"
    np.savez(no_touch, **arrays)
    assert "no touch data" in _error(["viz", "keyposes", str(no_touch), "--out", str(tmp_path / "x.png")], capsys)
    assert not (tmp_path / "x.png").exists()


def test_viz_needs_a_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        main(["viz"])
    assert e.value.code == 2 and "keyposes" in capsys.readouterr().err
