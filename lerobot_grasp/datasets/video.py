"""The video decoder of our datasets: torchcodec where it works here, else PyAV -- said in one line.

LeRobot picks torchcodec when it is installed; without system FFmpeg libraries it cannot decode,
and LeRobot then logs the failure (depending on the torchcodec version, with every libtorchcodec
loading traceback) before falling back to PyAV.  Our data code asks :func:`video_backend` first and
passes the answer to LeRobot, so that check happens once, quietly, with one log line.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import logging
import warnings

log = logging.getLogger(__name__)


def torchcodec_problem() -> str | None:
    """Why torchcodec cannot decode videos on this machine, or None when it can."""
    if importlib.util.find_spec("torchcodec") is None:
        return "not installed"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            core = importlib.import_module("torchcodec._core")
    except Exception as exc:  # noqa: BLE001  (older releases raise here, with every loading traceback)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return f"cannot load: {first[:120]}"
    if getattr(core, "ffmpeg_major_version", True) is None:
        return "no FFmpeg libraries"
    return None


@functools.cache
def video_backend() -> str:
    """``"torchcodec"`` when it can decode here, else ``"pyav"`` (logged once)."""
    problem = torchcodec_problem()
    if problem is None:
        return "torchcodec"
    log.warning("torchcodec unavailable (%s): using PyAV", problem)
    return "pyav"
