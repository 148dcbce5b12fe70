"""The real third-party scenes the tests need (../shared/scenes beside the repository, or
$SOS_BENCH_SCENES_DIR): tests that use them fail, never skip, when the folder is missing."""

from sos_bench.datasets import shared_scenes_dir

SCENES = shared_scenes_dir()
