"""Bayesian Policy Morphing: the ensemble (ensemble.py), β (belief.py), ρ (value_improvement.py),
eq. 3 (selection.py), the prior library (library.py), and the algorithm (bpm.py).

The public names below are what other learners use; the library fine-tuning baseline shares BPM's
ensemble of priors and its prior selection (eq. 3) through them."""

from bpm_control.learning.bpm.bpm import BPM
from bpm_control.learning.bpm.config import BPMConfig
from bpm_control.learning.bpm.ensemble import BehaviourEnsemble, MemberInfo
from bpm_control.learning.bpm.selection import member_posterior, select_prior

__all__ = ["BPM", "BPMConfig", "BehaviourEnsemble", "MemberInfo", "member_posterior", "select_prior"]
