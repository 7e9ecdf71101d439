"""``retarget track``: MediaPipe hand tracking of a video or camera, in its own environment.

MediaPipe 0.10.21, the last release that bundles its hand model, needs numpy < 2; retarget
needs numpy 2. So the tracker (:data:`retarget.tracker.SCRIPT`, a standalone program) runs
under the Python of a separate environment, found in this order: ``--python PATH``,
``$RETARGET_TRACKER_PYTHON``, this interpreter if it can import MediaPipe, the environment
``retarget track --setup`` makes by default (:data:`DEFAULT_ENV`); else one error line says
how to make it. The tracker writes a keypoint file (``--output``) that ``retarget map
--input-kind keypoints`` reads and / or publishes keypoint messages (``--publish``) that
``retarget teleop --source zmq://HOST:PORT`` consumes.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any

from retarget.cli.common import add_command
from retarget.errors import InputError, OutputError, SourceError
from retarget.io.files import check_writable, refuse_overwriting
from retarget.teleop.exposure import warn_if_exposed
from retarget.tracker import SCRIPT

#: where ``retarget track --setup`` makes the environment by default, and where it is looked for
DEFAULT_ENV = Path("~/.venvs/retarget-tracker")
ENV_VARIABLE = "RETARGET_TRACKER_PYTHON"
#: the default ``--publish`` address (``retarget teleop --source zmq://127.0.0.1:5557``)
DEFAULT_PUBLISH = "tcp://127.0.0.1:5557"
MEDIAPIPE = "mediapipe==0.10.21"
#: what the tracker needs beside MediaPipe, installed first: MediaPipe's own requirements
#: that ``mediapipe.solutions.hands`` imports (jax, sentencepiece and sounddevice it never
#: does; the GUI build of OpenCV is replaced by the headless one), numpy < 2, and pyzmq
REQUIREMENTS = (
    "numpy>=1.26,<2",
    "opencv-contrib-python-headless>=4.8,<4.12",
    "protobuf>=4.25.3,<5",
    "absl-py",
    "attrs>=19.1.0",
    "flatbuffers>=2.0",
    "matplotlib",
    "pyzmq>=25",
)
#: CPython versions MediaPipe 0.10.21 has wheels for
PYTHONS = ((3, 9), (3, 12))
#: the lines MediaPipe's native code logs on stderr for every run (glog / absl / TFLite)
NOISE = re.compile(
    rb"^([WI]\d{4} [\d:.]+ +\d+ \S+:\d+\]|INFO: Created TensorFlow Lite"
    rb"|WARNING: All log messages before absl::InitializeLog)"
)
#: what --setup does, by hand
BY_HAND = (
    "python3 -m venv DIR && DIR/bin/pip install "
    + " ".join(f"'{r}'" if "<" in r or ">" in r else r for r in REQUIREMENTS)
    + f" && DIR/bin/pip install --no-deps {MEDIAPIPE}"
)

DESCRIPTION = f"""\
Track a hand in a video or a camera with MediaPipe: 21 keypoints per frame (world landmarks,
metres), the hand's side and MediaPipe's confidence; written to an .npz (--output) and / or
published on ZeroMQ (--publish) for `retarget teleop --source zmq://HOST:PORT`.

  retarget track --video hand.mp4 --output keypoints.npz
  retarget map --from human --to sdh8 --input-kind keypoints --input keypoints.npz --output out.csv
  retarget track --camera 0 --publish           # binds {DEFAULT_PUBLISH}
  retarget teleop --from human --to sdh8 --source zmq://127.0.0.1:5557

The tracker runs in its own Python environment (MediaPipe 0.10.21, the last release bundling
the hand model, needs numpy<2): --python PATH, else ${ENV_VARIABLE}, else this Python if it
has MediaPipe, else {DEFAULT_ENV}. Make that environment once with
`retarget track --setup [DIR]` (default {DEFAULT_ENV}; about a minute, 430 MB), which is:
  {BY_HAND}
(`pip install {MEDIAPIPE} pyzmq` in any Python 3.9-3.12 works too, with jax and the GUI
build of OpenCV it does not need.)
Newer MediaPipe (0.10.30 and later ship no hand model): --hand-landmarker hand_landmarker.task.

The .npz holds keypoints (T, 21, 3) [m] (NaN without a hand), time (T,) [s], handedness (T,)
(right, left, or "" without a hand) and confidence (T,) (MediaPipe's handedness score; 0
without a hand). Each message: {{"keypoints": [[x, y, z], ...] or null, "handedness": "right",
"confidence": 0.97, "stamp": SECONDS_SINCE_EPOCH, "frame": K}}.
"""


def register(subparsers: Any) -> None:
    """Add the ``track`` subcommand."""
    p = add_command(
        subparsers,
        "track",
        "track a hand in a video or camera (MediaPipe, in its own environment)",
        DESCRIPTION,
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument("--video", metavar="FILE", help="track the frames of a video file")
    source.add_argument("--camera", metavar="N", type=int, help="track camera N (OpenCV's index)")
    p.add_argument(
        "--output", metavar="FILE.npz", help="write every frame's keypoints to this .npz"
    )
    p.add_argument(
        "--publish",
        metavar="ADDR",
        nargs="?",
        const=DEFAULT_PUBLISH,
        help=f"publish each frame on ZeroMQ, binding ADDR (default {DEFAULT_PUBLISH})",
    )
    p.add_argument(
        "--hand",
        choices=("any", "right", "left"),
        default="any",
        help="which hand to report when both are seen (default any: the likelier one)",
    )
    p.add_argument(
        "--hand-landmarker",
        metavar="FILE.task",
        help="use MediaPipe's Tasks API with this hand landmarker model bundle (newer MediaPipe)",
    )
    p.add_argument("--frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of frames")
    p.add_argument(
        "--paced", action="store_true", help="deliver a video at its own frame rate, as live"
    )
    p.add_argument(
        "--mirrored", action="store_true", help="the frames are a mirror image (a selfie view)"
    )
    p.add_argument(
        "--model-complexity", type=int, choices=(0, 1), default=1, help="0 lite, 1 full model"
    )
    p.add_argument("--min-detection", type=float, default=0.5, help="MediaPipe's, default 0.5")
    p.add_argument("--min-tracking", type=float, default=0.5, help="MediaPipe's, default 0.5")
    p.add_argument(
        "--python",
        metavar="PATH",
        help=f"the tracker environment's Python (default ${ENV_VARIABLE}, ...); with --setup, "
        "the Python to make the environment from",
    )
    p.add_argument(
        "--setup",
        metavar="DIR",
        nargs="?",
        const=str(DEFAULT_ENV),
        help=f"make the tracker environment in DIR (default {DEFAULT_ENV}) and exit",
    )
    p.add_argument(
        "--check", action="store_true", help="report the tracker environment (versions, model)"
    )
    p.add_argument("--verbose", action="store_true", help="show MediaPipe's own log lines")
    p.set_defaults(run=run)


# ---------------------------------------------------------------------- the environment
def _usable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def missing_environment_message() -> str:
    """The one line that says how to make the tracker environment."""
    return (
        "no tracker environment: MediaPipe runs in a Python of its own (mediapipe 0.10.21, the "
        "last release bundling the hand model, needs numpy<2); make it once with `retarget "
        f"track --setup` (a virtual environment in {DEFAULT_ENV}, found there), or pass "
        f"--python PATH or set {ENV_VARIABLE} to a Python 3.9-3.12 with `pip install "
        f"{MEDIAPIPE} pyzmq` (retarget track --help)"
    )


def tracker_python(explicit: str | None = None) -> tuple[str, str]:
    """The tracker's Python and where it came from: ``explicit`` (``--python``), then
    ``$RETARGET_TRACKER_PYTHON``, then this interpreter if it has MediaPipe and OpenCV, then
    :data:`DEFAULT_ENV`; else :class:`InputError` saying how to make the environment."""
    for value, what in ((explicit, "--python"), (os.environ.get(ENV_VARIABLE), ENV_VARIABLE)):
        if value:
            path = Path(value).expanduser()
            if not _usable(path):
                raise InputError(
                    f"{what} {value}: no such Python (not an executable file); "
                    f"{missing_environment_message()}"
                )
            return str(path), what
    if importlib.util.find_spec("mediapipe") and importlib.util.find_spec("cv2"):
        return sys.executable, "this Python"
    default = DEFAULT_ENV.expanduser() / "bin" / "python"
    if _usable(default):
        return str(default), str(DEFAULT_ENV)
    raise InputError(missing_environment_message())


def _forward(stream: IO[bytes], out: IO[bytes], verbose: bool) -> None:
    """Copy the tracker's stderr to ours, line by line (``\\r`` ends a progress line too),
    without MediaPipe's native log lines unless ``verbose``."""
    pending = b""
    while True:
        chunk = stream.read1(4096) if hasattr(stream, "read1") else stream.read(4096)
        if not chunk:
            break
        pending += chunk
        parts = re.split(rb"(\r|\n)", pending)
        pending = parts.pop() if len(parts) % 2 else b""
        for text, end in zip(parts[::2], parts[1::2]):
            if verbose or not NOISE.match(text):
                out.write(text + end)
        out.flush()
    if pending and (verbose or not NOISE.match(pending)):
        out.write(pending)
        out.flush()


def run_tracker(python: str, arguments: list[str], verbose: bool = False) -> int:
    """Run the tracker program under ``python`` with ``arguments``; its stdout is ours, its
    stderr is forwarded (:func:`_forward`; OpenCV's log is off unless ``verbose``). SIGTERM is passed on to it (Ctrl-C reaches it
    from the terminal), and it is waited for, so that it writes its output. Returns its exit
    code (1 if it died of a signal, which is reported)."""
    command = [python, "-I", str(SCRIPT), *arguments]
    env = dict(os.environ)
    if not verbose:  # the tracker reports what went wrong; OpenCV's own lines repeat it
        env.setdefault("OPENCV_LOG_LEVEL", "OFF")
    try:
        child = subprocess.Popen(command, stderr=subprocess.PIPE, env=env)
    except OSError as exc:
        raise InputError(f"cannot run the tracker with {python}: {exc.strerror or exc}") from None
    assert child.stderr is not None
    forwarder = threading.Thread(
        target=_forward, args=(child.stderr, sys.stderr.buffer, verbose), daemon=True
    )
    forwarder.start()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, lambda *_: child.send_signal(signal.SIGTERM))
    try:
        while True:
            try:
                code = child.wait()
                break
            except KeyboardInterrupt:  # the tracker got it too: wait for it to finish
                with contextlib.suppress(ProcessLookupError):
                    child.send_signal(signal.SIGINT)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        forwarder.join(timeout=5)
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        print(f"retarget track: error: the tracker ({python}) died of {name}", file=sys.stderr)
        return 1
    return code


# ---------------------------------------------------------------------- --setup
def _python_version(python: str) -> tuple[int, int]:
    try:
        out = subprocess.run(
            [python, "-I", "-c", "import sys; print(*sys.version_info[:2])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError) as exc:
        raise InputError(f"--python {python}: cannot run it ({exc})") from None
    return int(out[0]), int(out[1])


def _step(command: list[str], what: str) -> None:
    print(f"retarget track --setup: {what}", flush=True)
    try:
        done = subprocess.run(command)
    except OSError as exc:
        raise OutputError(f"{what}: cannot run {command[0]}: {exc.strerror or exc}") from None
    if done.returncode != 0:
        raise OutputError(f"{what} failed (exit code {done.returncode}): {' '.join(command)}")


def setup(folder: str, base: str | None = None, verbose: bool = False) -> Path:
    """Make (or complete) the tracker environment in ``folder`` from the Python ``base``
    (default: this one): a virtual environment with :data:`REQUIREMENTS`, then MediaPipe
    0.10.21 without its unused requirements, then a check run of the tracker. Returns its
    Python."""
    root = Path(folder).expanduser().absolute()
    python = base or sys.executable
    version = _python_version(python)
    if not PYTHONS[0] <= version <= PYTHONS[1]:
        low, high = (".".join(map(str, v)) for v in PYTHONS)
        raise InputError(
            f"{python} is Python {version[0]}.{version[1]}; {MEDIAPIPE} has wheels for CPython "
            f"{low} to {high}: pass --python with one of those (e.g. --python python3.12)"
        )
    if root.exists() and not (root / "pyvenv.cfg").is_file() and any(root.iterdir()):
        raise OutputError(f"--setup {root}: the folder exists and is not a virtual environment")
    env_python = root / "bin" / "python"
    if not _usable(env_python):
        _step([python, "-m", "venv", str(root)], f"making the virtual environment {root}")
    quiet = [] if verbose else ["-q"]
    pip = [str(env_python), "-m", "pip", "install", *quiet, "--disable-pip-version-check"]
    _step([*pip, *REQUIREMENTS], "installing numpy<2, OpenCV (headless), protobuf, pyzmq, ...")
    _step([*pip, "--no-deps", MEDIAPIPE], f"installing {MEDIAPIPE} (the bundled hand model)")
    print("retarget track --setup: checking that the tracker runs", flush=True)
    if run_tracker(str(env_python), ["--check"], verbose) != 0:
        raise OutputError(f"the tracker does not run in {root}: see the lines above")
    use = f"; use it with --python {env_python} or export {ENV_VARIABLE}={env_python}"
    if root == DEFAULT_ENV.expanduser().absolute():
        use = " (found there by default)"
    print(f"retarget track --setup: ready; the tracker's Python is {env_python}{use}")
    return env_python


# ---------------------------------------------------------------------- the command
def _tracker_arguments(args: argparse.Namespace) -> list[str]:
    """The tracker program's arguments for the command line ``args``, checked here first (a
    missing video, an unwritable output, a bad publish address) so that errors come before
    the model loads."""
    if args.video is None and args.camera is None:
        raise InputError("give --video FILE or --camera N (or --setup, --check)")
    if args.output is None and args.publish is None:
        raise InputError("give --output FILE.npz, --publish [ADDR], or both")
    out: list[str] = []
    if args.video is not None:
        if not Path(args.video).is_file():
            raise InputError(f"--video {args.video}: no such file")
        out += ["--video", str(Path(args.video).absolute())]
    else:
        out += ["--camera", str(args.camera)]
    if args.output is not None:
        if Path(args.output).suffix.lower() != ".npz":
            raise OutputError(f"--output {args.output}: the keypoint file is an .npz")
        refuse_overwriting(args.output, args.video, args.hand_landmarker)
        check_writable(args.output)
        out += ["--output", str(Path(args.output).absolute())]
    if args.publish is not None:
        if not re.fullmatch(r"(tcp://[^\s]+:\d+|ipc://\S+)", args.publish):
            raise SourceError(
                f"--publish {args.publish!r}: expected a ZeroMQ address tcp://HOST:PORT "
                f"(e.g. {DEFAULT_PUBLISH}) or ipc://PATH"
            )
        warn_if_exposed(args.publish, "the tracker's publisher")
        out += ["--publish", args.publish]
    if args.hand_landmarker is not None:
        if not Path(args.hand_landmarker).is_file():
            raise InputError(f"--hand-landmarker {args.hand_landmarker}: no such file")
        out += ["--hand-landmarker", str(Path(args.hand_landmarker).absolute())]
    if args.frames is not None:
        if args.frames < 1:
            raise InputError(f"--frames must be >= 1, got {args.frames}")
        out += ["--frames", str(args.frames)]
    if args.duration is not None:
        if not args.duration > 0:
            raise InputError(f"--duration must be a number of seconds > 0, got {args.duration}")
        out += ["--duration", repr(args.duration)]
    for name in ("min_detection", "min_tracking"):
        value = getattr(args, name)
        if not 0 <= value <= 1:
            raise InputError(f"--{name.replace('_', '-')} must be in [0, 1], got {value}")
    out += ["--hand", args.hand, "--model-complexity", str(args.model_complexity)]
    out += ["--min-detection", repr(args.min_detection), "--min-tracking", repr(args.min_tracking)]
    out += ["--paced"] * args.paced + ["--mirrored"] * args.mirrored
    return out


def run(args: argparse.Namespace) -> int:
    """Set up the environment, check it, or track."""
    if args.setup is not None:
        setup(args.setup, args.python, args.verbose)
        return 0
    if args.check:
        python, _ = tracker_python(args.python)
        extra = ["--hand-landmarker", args.hand_landmarker] if args.hand_landmarker else []
        return run_tracker(python, ["--check", *extra], args.verbose)
    arguments = _tracker_arguments(args)
    python, _ = tracker_python(args.python)
    return run_tracker(python, arguments, args.verbose)
