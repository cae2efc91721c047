"""The ideal keyposes of an episode, for the "Oracle" baselines (ChainedDiffuser (Oracle)): the
expert's, recorded on the evaluation's own world for the same task, variation and seed, and
found by the keypose discovery the training data uses (keyposes.subgoals.segment_episode)."""

from __future__ import annotations

from gravmad_core.keyposes.subgoals import segment_episode
from gravmad_core.methods import OracleKeypose

from .expert import ExpertFailed, ExpertRunner
from .recording import record_episode
from .world.world import World


def oracle_keyposes(world: World, runner: ExpertRunner, task_name: str, variation: int,
                    seed: int) -> list[OracleKeypose]:
    """The expert's keyposes of the episode (task_name, variation, seed), in order; ExpertFailed
    where the expert does not solve it. The world is left as the expert left it: the episode
    builds its task again."""
    episode, why = record_episode(world, runner, task_name, variation, seed)
    if episode is None:
        raise ExpertFailed(why)
    low = episode.low_dim
    seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], episode.meta["kind"])
    return [OracleKeypose(low["ee_position"][a], low["ee_orientation"][a], float(low["gripper_open"][a]),
                          low["joint_positions"][a]) for a in seg.keyposes]
