"""bfr-gym: learning null-space policies for robots with bounded functional redundancy.

Importing this package registers the Gymnasium environments; it does not import torch or rerun.
"""

from bfr_gym.errors import BfrGymError, ConfigurationError, InputError

__version__ = "0.1.0"

__all__ = ["BfrGymError", "ConfigurationError", "InputError", "__version__"]
