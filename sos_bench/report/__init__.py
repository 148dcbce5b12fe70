"""The report: a static HTML site of results (leaderboards, policy and episode pages with
depth-frame players) and episode videos. ``build_report`` is ``sos-bench report``;
``write_episode_video`` is ``sos-bench show --video``."""

from .site import ReportSite, build_report
from .video import write_episode_video

__all__ = ["ReportSite", "build_report", "write_episode_video"]
