"""A uniact-adapt workspace's simulated scene as a LeRobot robot of type `uniact_sim`.

Importing this package registers the type; LeRobot's scripts import it themselves when the
distribution is installed (`lerobot-record --robot.type=uniact_sim --robot.workspace=DIR ...`).
"""

from lerobot_robot_uniact_sim.config_uniact_sim import UniactSimConfig
from lerobot_robot_uniact_sim.uniact_sim import UniactSim

__all__ = ["UniactSim", "UniactSimConfig"]
