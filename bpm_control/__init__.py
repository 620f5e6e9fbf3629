"""bpm_control: fault-tolerant reaching for a hyper-redundant arm with Bayesian Policy Morphing."""
from bpm_control.models import Arm

__all__ = ["Arm"]
__version__ = "0.1.0"
