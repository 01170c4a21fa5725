"""Policies scored against the nominal trajectories (thesis section 7.4.5)."""

from contactbench.policies.base import (
    MANIFEST,
    OpenLoopPolicy,
    Policy,
    PolicyManifest,
    load_policy,
)

__all__ = ["MANIFEST", "OpenLoopPolicy", "Policy", "PolicyManifest", "load_policy"]
