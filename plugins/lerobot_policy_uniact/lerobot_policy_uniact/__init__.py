"""A uniact-adapt head as a LeRobot policy of type `uniact`.

Importing this package registers the type; LeRobot's scripts import it themselves when the
distribution is installed. `uniact-adapt export` writes the folder `--policy.path` loads.
"""

from lerobot_policy_uniact.configuration_uniact import UniactConfig
from lerobot_policy_uniact.modeling_uniact import UniactPolicy
from lerobot_policy_uniact.processor_uniact import make_uniact_pre_post_processors

__all__ = ["UniactConfig", "UniactPolicy", "make_uniact_pre_post_processors"]
