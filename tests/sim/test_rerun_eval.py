"""`gravmad-sim eval --rerun DIR`: an episode logged through its ports is the same episode, and its
recording holds every view the issue lists (camera, scene cloud, sub-goals, GravMaps, keyposes,
the executed path, the outcome), read back by Rerun's own CLI."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

from gravmad_core.methods.chained_diffuser import OracleKeypose
from gravmad_core.model.inference import PredictedKeypose
from gravmad_core.viz.rerun_live import EpisodeRecorder
from sim_bridge.evaluation import run_episode
from sim_bridge.world.world import World

TASK, VARIATION, SEED = "open_drawer", 0, 3


class ExpertReplay:
    """A policy port that plays the expert's keyposes of the episode in order (given as an oracle)."""

    def set_oracle(self, keyposes: Sequence[OracleKeypose]) -> None:
        self.keyposes = list(keyposes)

    def reset(self, seed: int) -> None:
        self.step = 0

    def next_keypose(self, view, robot, instruction, goal) -> PredictedKeypose:
        if self.step >= len(self.keyposes):
            raise ValueError("the expert's keyposes are all played")
        k = self.keyposes[self.step]
        self.step += 1
        return PredictedKeypose(k.position, k.quat_xyzw, k.gripper_open)


@pytest.fixture(scope="module")
def world():
    w = World(("front",), image_size=64)
    yield w
    w.close()


def test_a_recorded_episode_is_the_same_episode_and_rerun_reads_every_view(world, runner, tmp_path) -> None:
    plain = run_episode(ExpertReplay(), world, runner, TASK, VARIATION, SEED)
    out = tmp_path / "episode.rrd"
    recorder = EpisodeRecorder(out, f"{TASK}-{VARIATION}-{SEED}")
    recorded = run_episode(ExpertReplay(), world, runner, TASK, VARIATION, SEED,
                           on_tick=lambda: recorder.hand(world.robot.state().ee_position, world.time), recorder=recorder)
    assert (recorded.success, recorded.steps, recorded.reason) == (plain.success, plain.steps, plain.reason)
    assert recorded.steps >= 2
    assert [p.name for p in tmp_path.iterdir()] == ["episode.rrd"]  # no temporary left
    rerun = str(Path(sys.executable).parent / "rerun")
    subprocess.run([rerun, "rrd", "verify", str(out)], check=True, capture_output=True, timeout=120)
    chunks = subprocess.run([rerun, "rrd", "print", str(out)], check=True, capture_output=True, text=True,
                            timeout=120).stdout.splitlines()
    for entity, component in (("/world/front/rgb", "Image:buffer"), ("/world/front", "Pinhole:image_from_camera"),
                              ("/world/scene", "Points3D:positions"), ("/world/objects", "Boxes3D:labels"),
                              ("/world/subgoals", "Points3D:labels"), ("/world/gravmap/cost", "Points3D:colors"),
                              ("/world/gravmap/gripper", "Points3D:colors"), ("/world/keyposes/K0", "Transform3D:translation"),
                              ("/world/keyposes/K1", "TransformAxes3D:axis_length"),
                              ("/world/executed_path", "LineStrips3D:strips"), ("/outcome", "TextLog:text")):
        assert any(f" - {entity} - " in line and component in line for line in chunks), (entity, component)


def test_an_episode_that_raises_leaves_no_recording(world, runner, tmp_path) -> None:
    class Broken(ExpertReplay):
        def next_keypose(self, view, robot, instruction, goal):
            raise RuntimeError("the policy crashed")

    recorder = EpisodeRecorder(tmp_path / "episode.rrd", "broken")
    with pytest.raises(RuntimeError, match="crashed"):
        run_episode(Broken(), world, runner, TASK, VARIATION, SEED, recorder=recorder)
    assert list(tmp_path.iterdir()) == []
