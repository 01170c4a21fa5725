"""contactbench: a benchmark and dataset suite for contact-rich manipulation."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("contactbench")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

from contactbench.envs.registry import register_all as _register_all

_register_all()

__all__ = ["__version__"]
