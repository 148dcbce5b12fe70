"""Habitat interoperability: episode sets to and from habitat-lab's PointNav-v1 datasets."""

from .import_ import *  # noqa: F401,F403  (split by job in the next commit)
from .import_ import read_json_gz, write_json_gz  # noqa: F401
