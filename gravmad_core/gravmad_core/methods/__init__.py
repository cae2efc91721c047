"""The paper's baseline systems that are not a preset of the learned policy, each an episode
policy port (gravmad_core.episode.Policy) beside GravMAD's KeyposePredictor, and `load_system`:
one name for either (a checkpoint folder or a method's name) wherever systems are compared."""

from .chained_diffuser import ChainedDiffuserPolicy, OracleGuided, OracleKeypose
from .systems import METHODS, describe_system, is_method, load_system, system_name
from .voxposer import VoxPoserConfig, VoxPoserPolicy

__all__ = ["METHODS", "ChainedDiffuserPolicy", "OracleGuided", "OracleKeypose", "VoxPoserConfig", "VoxPoserPolicy", "describe_system", "is_method", "load_system",
           "system_name"]
