"""Environments: the registration table, the pybullet backend and the tasks."""

from contactbench.envs.registry import ENVS, REGISTRY, EnvEntry, register_all

__all__ = ["ENVS", "REGISTRY", "EnvEntry", "register_all"]
