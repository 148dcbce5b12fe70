"""The report: a static HTML site of results (leaderboards, policy and episode pages with
depth-frame players) and episode videos. ``build_report`` is ``sos-bench report``;
``write_episode_video`` is ``sos-bench show --video``.

Importing the package is cheap (the CLI reads its defaults); the builders load on first use.
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_FRAME_SIZE",
    "DEFAULT_WORST",
    "ReportSite",
    "build_report",
    "write_episode_video",
]

#: Episode pages for each policy's this many worst episodes in each mode (``model``).
DEFAULT_WORST = 3
#: Height and width (pixels) of the player's depth frames.
DEFAULT_FRAME_SIZE = 64


def __getattr__(name: str):
    if name in ("ReportSite", "build_report"):
        from . import site

        return getattr(site, name)
    if name == "write_episode_video":
        from .video import write_episode_video

        return write_episode_video
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
