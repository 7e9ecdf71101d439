"""The hand tracker that ``retarget track`` runs, in an environment of its own.

:data:`SCRIPT` (``mediapipe_hands.py``) is a standalone program, not a module of this package:
MediaPipe 0.10.21, the last release that bundles its hand model, needs numpy < 2 while
retarget needs numpy 2, so the tracker runs under another Python (``retarget track --python``,
``$RETARGET_TRACKER_PYTHON``; ``retarget track --setup DIR`` makes that environment). It
imports only the standard library, numpy, OpenCV, MediaPipe and pyzmq, never retarget (the
layering contract and a test check it), and talks to the rest of the project only through its
output file and its ZeroMQ messages (:mod:`retarget.teleop.devices.messages`). Nothing here
imports it.
"""

from __future__ import annotations

from pathlib import Path

#: the tracker program, run as ``PYTHON -I SCRIPT ...``
SCRIPT = Path(__file__).resolve().with_name("mediapipe_hands.py")
