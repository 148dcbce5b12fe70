"""The `sos-bench` command line: thin click commands over the library, one module per group.

    common.py      what the commands share: one-line user errors, the SCENE and executor
                   options, the --episodes / --dataset / --split resolution
    scenes.py      scenes info | grid | show | render
    episodes.py    generate, stats, show (--video)
    evaluation.py  evaluate, leaderboard, verify
    learn.py       train (the learn extra)
    interop.py     export, import (habitat-lab PointNav-v1)
    report.py      report (the HTML site, sos_bench.report)
    cache.py       cache info | clear
    demo.py        demo (``sos_bench.demo.run_demo``)

``main`` is the group; ``python -m sos_bench.cli`` runs it.
"""

from __future__ import annotations

import click

from .. import __version__
from ..spec import SPEC_VERSION
from . import cache, demo, episodes, evaluation, interop, learn, report, scenes

__all__ = ["main"]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(
    __version__,
    "--version",
    prog_name="sos-bench",
    message=f"%(prog)s %(version)s (spec {SPEC_VERSION})",
)
def main() -> None:
    """sos-bench: the benchmark for perceptive inspection.

    A robot must reach, by the shortest path, any viewpoint from which a 3D target is visible.
    SCENE arguments take three forms: a mesh file (.glb/.gltf/.obj/.ply), a ROS map YAML, or
    procedural:SEED (the embedded default apartments; procedural-v2:SEED, the second
    generator).
    """


for _command in (
    scenes.scenes,
    episodes.generate,
    episodes.stats,
    episodes.show,
    evaluation.evaluate,
    evaluation.leaderboard,
    evaluation.verify,
    learn.train_command,
    interop.export_command,
    interop.import_command,
    report.report,
    cache.cache,
    demo.demo,
):
    main.add_command(_command)
