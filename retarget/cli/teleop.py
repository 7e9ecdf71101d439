"""``retarget teleop``: the live loop from the command line.

A thin layer over :mod:`retarget.teleop.session`: the arguments become
:class:`~retarget.teleop.session.SessionOptions`, :func:`~retarget.teleop.session.build_session`
checks them and builds the session, ``--view`` adds a :class:`~retarget.viewer.sink.ViewerSink`,
the session runs and its statistics are printed.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from retarget.cli.common import add_command, hand_pair
from retarget.cli.follow import add_obstacle_options
from retarget.errors import TeleopError, ViewerError
from retarget.mappings import METHODS
from retarget.teleop.bimanual import BimanualLoop
from retarget.teleop.bimanual_session import BimanualOptions, build_bimanual, load_bimanual_file
from retarget.teleop.devices.messages import MAX_BYTES
from retarget.teleop.filters import FILTERS
from retarget.teleop.loop import FILTER_TARGETS
from retarget.teleop.safety import SafetyConfig
from retarget.teleop.session import SessionOptions, TeleopSession, build_session
from retarget.teleop.sinks.lerobot import LeRobotSink, PairLeRobotSink, check_lerobot_output
from retarget.teleop.sources.direct import KeyboardSource
from retarget.viewer.bimanual import BimanualViewer, PairSpec
from retarget.viewer.pair_viewer import PairViewer
from retarget.viewer.sink import BimanualViewerSink, ViewerSink

DESCRIPTION = """\
Run the live teleoperation loop: take the newest operator frame from SOURCE, map it from the
master hand to the slave, make it safe (joint limits, velocity limits, NaN/out-of-range
rejection, a watchdog), and send the command to the sinks (--record, --publish, --view).

Sources (--source):
  synthetic              a scripted operator (power grasp, pinch, spread, repeated)
  replay:FILE            a recording (.csv/.npz of master joints; a device text file with
                         --layout, e.g. --layout graspdb14), at its own timing x --replay-speed
                         (0 = one frame per tick); the loop stops at its end
  zmq://HOST:PORT        glove frames from a ZeroMQ publisher: JSON {"names": [...],
                         "values": [...], "stamp": seconds, "wrist": {...} optional}; or a
                         hand tracker's keypoints (`retarget track --publish`): {"keypoints":
                         [[x, y, z], ...21] or null, "handedness": "right", "confidence": 0.97,
                         "stamp": seconds}, the master (human) fitted to each frame; frames
                         without a hand, below --min-confidence or of the other hand rejected;
                         OpenXR hands: "layout": "openxr", 26 joints, "orientations" (the wrist
                         joint's pose drives --arm); any message may name its "side" (left /
                         right): two hands can share one stream
  serial:PORT            a CyberGlove (e.g. serial:/dev/ttyUSB0) with --glove-calibration
  keyboard               spread/size/curl by keys: q/a, w/s, e/d; space = origin; x = stop
  gamepad[:DEVICE]       the same three axes from a joystick (default /dev/input/js0)

Wrist poses for --arm: --pose-source replay:POSES.csv | synthetic | zmq://HOST:PORT (or the
"wrist" field of zmq glove frames when --pose-source is left out).

Two hands at once: --left MASTER:SLAVE --right MASTER:SLAVE (e.g. --left human_left:allegro_left
--right human:allegro), or --session FILE.toml (see retarget.teleop.bimanual_session). Both
pairs tick on one clock, each with its own source (--left-source / --right-source, default
--source; one zmq:// stream may carry both hands, each message naming its "side"; a replay of
a two-hand recording replays each side), its own calibration (--left-calibration /
--right-calibration), safety and watchdog, and with --arm (or --left-arm / --right-arm) its own
arm, standing at --left-base / --right-base X Y Z ROLL PITCH YAW in the wrist poses' frame.
--record / --record-input hold both hands: columns left/JOINT, right/JOINT in a CSV or NPZ;
topics /retarget/left/... and /retarget/right/... in a .mcap. --publish sends both hands'
commands, each message naming its "side"; --view shows both pairs in one page.

Runs until --duration seconds, the end of a replay, or Ctrl-C / SIGTERM; the recording is
flushed in chunks while running and finished on stop, with the loop statistics saved as
FILE.stats.json. A .mcap recording is a ROS 2 bag: sensor_msgs/msg/JointState on
/retarget/input/joint_states (the operator) and /retarget/joint_states (the commands, arm joints
first with --arm), geometry_msgs/msg/PoseStamped on /retarget/wrist_pose and, with --arm,
tf2_msgs/msg/TFMessage on /tf (world -> ur5_base -> palm; two hands: left/ur5_base, left/palm,
...), stamped with wall time; after a kill, `retarget recover FILE.mcap` writes its summary.

--record-lerobot DIR writes the session as a LeRobot dataset (the extra 'lerobot'): action =
the commands, observation.state = the previous command, observation.master, .subspace, .wrist;
two hands: both in every feature, left/ then right/. During the run it records into the bag
DIR.session.mcap (crash-safe), exported through lerobot when the run ends and then removed;
after a kill or a failed export: `retarget export DIR.session.mcap --output DIR`.
"""


def register(subparsers: Any) -> None:
    """Add ``teleop``."""
    p = add_command(
        subparsers, "teleop", "run the live teleoperation loop", description=DESCRIPTION
    )
    p.add_argument("--from", dest="master", default="human", help="master hand (default human)")
    p.add_argument("--to", dest="slave", metavar="SLAVE", help="slave hand (one-hand session)")
    p.add_argument("--left", metavar="MASTER:SLAVE", help="two hands: the left pair")
    p.add_argument("--right", metavar="MASTER:SLAVE", help="two hands: the right pair")
    p.add_argument("--session", metavar="FILE.toml", help="two hands: a session file")
    for side in ("left", "right"):
        p.add_argument(f"--{side}-source", metavar="SPEC", help=f"the {side} hand's source")
        p.add_argument(f"--{side}-pose-source", metavar="SPEC", help=f"the {side} arm's poses")
        p.add_argument(f"--{side}-arm", metavar="ARM", help=f"the {side} arm (default --arm)")
        p.add_argument(f"--{side}-calibration", metavar="FILE", help=f"the {side} operator's")
        p.add_argument(
            f"--{side}-base",
            type=float,
            nargs=6,
            metavar=("X", "Y", "Z", "R", "P", "Y"),
            help=f"the {side} arm's base in the wrist poses' frame [m, rad]",
        )
    p.add_argument("--method", default="subspace", help=f"one of: {', '.join(METHODS)}")
    p.add_argument("--source", help="operator source (see above)")
    p.add_argument("--calibration", metavar="FILE", help="operator calibration (JSON)")
    p.add_argument("--layout", help="device layout (cyberglove22, graspdb14, or a .toml file)")
    p.add_argument(
        "--glove-calibration", metavar="FILE", help="CyberGlove raw-to-angle file (JSON)"
    )
    p.add_argument("--glove-bits", type=int, default=16, choices=(8, 16), help="serial mode")
    p.add_argument(
        "--glove-stream", action="store_true", help="serial glove streams (S) instead of polls (G)"
    )
    p.add_argument("--replay-speed", type=float, default=1.0, help="replay speed (0 = per tick)")
    p.add_argument("--rate", type=float, help="loop rate [Hz] (default 100)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument(
        "--record",
        metavar="FILE",
        help="record the commands (.csv or .npz); .mcap: a ROS 2 bag of the input, the commands "
        "and the wrist poses (the extra 'ros')",
    )
    p.add_argument(
        "--record-input", metavar="FILE", help="record the master frames too (.csv, .npz, .mcap)"
    )
    p.add_argument(
        "--record-lerobot",
        metavar="DIR",
        help="record the session as a LeRobot dataset in the new folder DIR (one episode; two "
        "hands: both in every feature, left/ then right/); recorded into DIR.session.mcap "
        "during the run, exported when it ends (the extra 'lerobot')",
    )
    p.add_argument(
        "--lerobot-task", default="", metavar="TEXT", help="the dataset's task text per frame"
    )
    p.add_argument("--publish", metavar="ADDR", help="publish commands on ZeroMQ (tcp://*:5556)")
    p.add_argument("--view", action="store_true", help="show master and slave in meshcat")
    p.add_argument("--view-host", default="127.0.0.1", help="meshcat host (default 127.0.0.1)")
    p.add_argument("--view-port", type=int, help="meshcat port (default: a free one)")
    p.add_argument("--view-rate", type=float, default=30.0, help="viewer updates per second")
    p.add_argument("--arm", help="an arm carrying the slave (ur5) that follows --pose-source")
    p.add_argument("--pose-source", help="wrist poses for --arm (see above)")
    add_obstacle_options(p)
    p.add_argument("--filter", default="none", choices=FILTERS, help="smoothing (default none)")
    p.add_argument("--filter-on", default="subspace", choices=FILTER_TARGETS)
    p.add_argument("--cutoff", type=float, default=5.0, help="low-pass cutoff [Hz]")
    p.add_argument("--min-cutoff", type=float, default=1.0, help="One-Euro min cutoff [Hz]")
    p.add_argument("--beta", type=float, default=0.5, help="One-Euro speed coefficient")
    p.add_argument("--stale-after", type=float, default=0.25, help="watchdog hold after [s]")
    p.add_argument("--safe-after", type=float, default=2.0, help="move to safe pose after [s]")
    p.add_argument("--safe-speed", type=float, default=0.2, help="fraction of velocity limits")
    p.add_argument("--velocity-scale", type=float, default=1.0, help="fraction of velocity limits")
    p.add_argument(
        "--input-margin", type=float, default=0.5, help="reject values this far past limits"
    )
    p.add_argument(
        "--wrist-workspace",
        type=float,
        default=2.0,
        metavar="M",
        help="with --arm: reject wrist poses farther than M metres (per axis) from the first "
        "one (default 2)",
    )
    p.add_argument(
        "--wrist-jump",
        type=float,
        default=0.1,
        metavar="M",
        help="with --arm: reject a wrist pose that moved more than M metres since the previous "
        "one (default 0.1); the arm holds, then catches up at --safe-speed",
    )
    p.add_argument(
        "--min-confidence",
        type=float,
        default=0.6,
        metavar="C",
        help="reject a hand tracker's keypoint frames of confidence below C (0..1, default "
        "0.6; MediaPipe's is its handedness score) and those without a hand",
    )
    p.add_argument("--max-bytes", type=int, default=MAX_BYTES, help="largest network message")
    p.add_argument(
        "--realtime",
        type=int,
        metavar="PRIO",
        help="run the loop with real-time priority PRIO (1..99, SCHED_FIFO; Linux, needs root "
        "or CAP_SYS_NICE)",
    )
    p.add_argument(
        "--contact-rate",
        type=float,
        default=20.0,
        metavar="HZ",
        help="sample the slave's contact measures (deepest self-penetration, pinch gap) of the "
        "commands HZ times a second (default 20; 0: off); in the summary and the statistics",
    )
    p.add_argument(
        "--avoid-collisions",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="move every mapped command the least distance out of the slave's self-collision, "
        "within its limits (subspace, joint, geometric: a post-step, off by default; "
        "fingertip: a constraint of the IK, on by default where the slave has collision "
        "geometry)",
    )
    p.add_argument(
        "--pinch",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="close the slave's corresponding tips to contact when the master pinches "
        "(within the slave descriptor's [fingertip] pinch_mm; default: with "
        "--avoid-collisions; fingertip: on where the slave can oppose)",
    )
    p.add_argument("--quiet", action="store_true", help="no live status line")
    # what --session refuses when given: each side's settings come from the file
    flags = {a.dest: a.option_strings[0] for a in p._actions if a.dest in SESSION_FILE_SETTINGS}
    p.set_defaults(run=run, hand_flags={d: (flags[d], p.get_default(d)) for d in flags})


def _safety(args: argparse.Namespace) -> SafetyConfig:
    return SafetyConfig(
        input_margin=args.input_margin,
        velocity_scale=args.velocity_scale,
        stale_after=args.stale_after,
        safe_after=args.safe_after,
        safe_speed=args.safe_speed,
        wrist_workspace=args.wrist_workspace,
        wrist_jump=args.wrist_jump,
        min_confidence=args.min_confidence,
    )


def session_options(args: argparse.Namespace) -> SessionOptions:
    """The session options of the parsed arguments (their values are checked here)."""
    if not args.slave:
        raise TeleopError(
            "give --to SLAVE (one hand), or --left MASTER:SLAVE and --right MASTER:SLAVE, or "
            "--session FILE.toml (two hands)"
        )
    if not args.source:
        raise TeleopError(
            "--source SOURCE is needed (synthetic, replay:FILE, zmq://HOST:PORT, ...)"
        )
    return SessionOptions(
        slave=args.slave,
        source=args.source,
        master=args.master,
        calibration=args.calibration,
        arm=args.arm,
        pose_source=args.pose_source,
        rate=args.rate if args.rate is not None else 100.0,
        duration=args.duration,
        realtime=args.realtime,
        record=args.record,
        record_input=args.record_input,
        publish=args.publish,
        **_hand_settings(args),
    )


def _hand_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The session options one hand's loop takes from the arguments alike for one hand and
    for each of two (mapping, input, arm scene, filter, safety, contacts)."""
    return {
        "method": args.method,
        "registry": tuple(args.registry or ()),
        "layout": args.layout,
        "glove_calibration": args.glove_calibration,
        "glove_bits": args.glove_bits,
        "glove_stream": args.glove_stream,
        "replay_speed": args.replay_speed,
        "max_bytes": args.max_bytes,
        "obstacles": tuple(args.obstacle),  # two hands: in each arm's own base frame
        "scene": args.scene,
        "self_collision": args.self_collision,
        "filter": args.filter,
        "filter_on": args.filter_on,
        "cutoff": args.cutoff,
        "min_cutoff": args.min_cutoff,
        "beta": args.beta,
        "safety": _safety(args),
        "contact_rate": args.contact_rate,
        "avoid_collisions": args.avoid_collisions,
        "pinch": args.pinch,
    }


#: the per-side options of two hands (``--left-source`` ...), as argparse destinations
SIDE_OPTIONS = ("source", "pose_source", "arm", "calibration", "base")
#: the hand settings a session file gives per side ([left] and [right]), as argparse
#: destinations: with --session, giving one on the command line is an error, not ignored
SESSION_FILE_SETTINGS = (
    "master", "source", "calibration", "arm", "pose_source", "method", "layout",
    "glove_calibration", "glove_bits", "glove_stream", "replay_speed", "max_bytes", "obstacle",
    "scene", "self_collision", "filter", "filter_on", "cutoff", "min_cutoff", "beta",
    "input_margin", "velocity_scale", "stale_after", "safe_after", "safe_speed",
    "wrist_workspace", "wrist_jump", "min_confidence", "contact_rate", "avoid_collisions",
    "pinch",
)  # fmt: skip


def _given_side_flags(args: argparse.Namespace) -> list[str]:
    """The per-side options given on the command line (``--left-arm`` ...)."""
    return [
        f"--{side}-{name.replace('_', '-')}"
        for side in ("left", "right")
        for name in SIDE_OPTIONS
        if getattr(args, f"{side}_{name}", None) is not None
    ]


def bimanual_options(args: argparse.Namespace) -> BimanualOptions:
    """The two-hand options of the parsed arguments (``--session`` or ``--left`` /
    ``--right``)."""
    if args.session:
        if args.left or args.right:
            raise TeleopError("give --session FILE.toml or --left / --right, not both")
        given = _given_side_flags(args) + [
            flag
            for dest, (flag, default) in getattr(args, "hand_flags", {}).items()
            if getattr(args, dest, default) != default
        ]
        if given:
            raise TeleopError(
                f"{given[0]}: with --session each side's settings come from the file "
                "(its [left] and [right] tables)"
            )
        return load_bimanual_file(
            args.session,
            registry=tuple(args.registry) if args.registry else None,
            rate=args.rate,
            duration=args.duration,
            record=args.record,
            record_input=args.record_input,
            publish=args.publish,
            realtime=args.realtime,
        )
    if not (args.left and args.right):
        raise TeleopError("two hands need both --left MASTER:SLAVE and --right MASTER:SLAVE")
    if args.slave:
        raise TeleopError("--to is for one hand; with --left / --right give each side's pair")
    settings = _hand_settings(args)
    sides = {}
    for side in ("left", "right"):
        master, slave = hand_pair(getattr(args, side), f"--{side}")
        source = getattr(args, f"{side}_source") or args.source
        if not source:
            raise TeleopError(f"the {side} hand needs a source: --{side}-source or --source")
        sides[side] = SessionOptions(
            slave=slave,
            master=master,
            source=source,
            calibration=getattr(args, f"{side}_calibration") or args.calibration,
            arm=getattr(args, f"{side}_arm") or args.arm,
            pose_source=getattr(args, f"{side}_pose_source") or args.pose_source,
            **settings,
        )
    zero = (0.0,) * 6
    options = BimanualOptions(
        left=sides["left"],
        right=sides["right"],
        rate=args.rate if args.rate is not None else 100.0,
        duration=args.duration,
        record=args.record,
        record_input=args.record_input,
        publish=args.publish,
        realtime=args.realtime,
        base_left=tuple(args.left_base or zero),
        base_right=tuple(args.right_base or zero),
    )
    for side in ("left", "right"):
        if getattr(args, f"{side}_base") is not None and not sides[side].arm:
            raise TeleopError(
                f"--{side}-base places the {side} arm: give --arm ARM (or --{side}-arm ARM)"
            )
    return options


def _bimanual_viewer_sink(args: argparse.Namespace, loop: BimanualLoop) -> BimanualViewerSink:
    """Start one meshcat server showing both pairs side by side (and their arms)."""
    specs = [
        PairSpec(
            side.master,
            side.slave,
            side.mapping.method,
            side.arm.arm if side.arm is not None else None,
        )
        for side in loop.sides.values()
    ]
    try:
        viewer = BimanualViewer.serve(specs[0], specs[1], host=args.view_host, port=args.view_port)
    except ViewerError as exc:  # the viewer names its own option; ours is --view-port
        raise ViewerError(str(exc).replace("--port", "--view-port")) from None
    print(f"viewer (both hands): {viewer.url}", flush=True)
    return BimanualViewerSink(viewer, rate=args.view_rate)


def _run_bimanual(args: argparse.Namespace) -> int:
    """Build the two-hand loop, run it, print the statistics of both sides."""
    options = bimanual_options(args)
    _check_view_options(args)
    if args.record_lerobot:
        check_lerobot_output(args.record_lerobot)  # before anything is built or written
    loop = build_bimanual(options, status=None if args.quiet else sys.stderr)
    dataset: PairLeRobotSink | None = None
    try:
        if args.record_lerobot:
            dataset = PairLeRobotSink(args.record_lerobot, loop.sides, task=args.lerobot_task)
            loop.sinks.append(dataset)
        if args.view:
            loop.sinks.append(_bimanual_viewer_sink(args, loop))
    except BaseException:
        for sink in loop.sinks:
            sink.discard()
        raise
    labels = ", ".join(
        f"{side} {lp.master.name} -> {lp.slave.name} from {lp.source.name}"
        for side, lp in loop.sides.items()
    )
    print(f"teleop two hands: {labels} at {loop.rate:g} Hz", flush=True)
    stats = loop.run(duration=options.duration)
    print(stats.summary())
    for warning in stats.all_warnings:
        print(f"retarget teleop: warning: {warning}", file=sys.stderr)
    for _, path in options.outputs:
        print(f"wrote {path} (both hands; statistics in {path}.stats.json)")
    if dataset is not None:
        print(f"wrote {dataset.output}: LeRobot dataset, 1 episode, {dataset.frames} frames")
    return 0


def _check_view_options(args: argparse.Namespace) -> None:
    """The viewer's options (checked with or without ``--view``, before anything is built)."""
    if not (math.isfinite(args.view_rate) and args.view_rate > 0):
        raise TeleopError(f"--view-rate {args.view_rate:g}: give updates per second > 0")
    if args.view_port is not None and not 1 <= args.view_port <= 65535:
        raise TeleopError(
            f"--view-port {args.view_port}: not a TCP port; give a number from 1 to 65535"
        )


def _viewer_sink(args: argparse.Namespace, session: TeleopSession) -> ViewerSink:
    """Start a meshcat server and the pair viewer for the session's hands (and arm)."""
    m = session.mapping
    try:
        viewer = PairViewer.serve(
            m.master,
            m.slave,
            host=args.view_host,
            port=args.view_port,
            method=m.method,
            arm=session.arm.arm if session.arm is not None else None,
        )
    except ViewerError as exc:  # the viewer names its own option; ours is --view-port
        raise ViewerError(str(exc).replace("--port", "--view-port")) from None
    print(f"viewer: {viewer.url}", flush=True)
    return ViewerSink(viewer, rate=args.view_rate)


def run(args: argparse.Namespace) -> int:
    """Build the session from the options, run it, print the statistics."""
    if args.left or args.right or args.session:
        return _run_bimanual(args)
    side_flags = _given_side_flags(args)
    if side_flags:
        raise TeleopError(
            f"{side_flags[0]} is for two hands (--left / --right or --session); one hand takes "
            "--source, --calibration, --arm, --pose-source"
        )
    options = session_options(args)
    _check_view_options(args)
    if args.record_lerobot:
        check_lerobot_output(args.record_lerobot)  # before anything is built or written
    session = build_session(options, status=None if args.quiet else sys.stderr)
    dataset: LeRobotSink | None = None
    try:
        if args.record_lerobot:
            dataset = _lerobot_sink(args, session)
            session.add_sink(dataset)
        if args.view:
            session.add_sink(_viewer_sink(args, session))
    except BaseException:
        session.discard()  # no partial output when setting up fails
        raise
    if args.source == "keyboard":
        print(KeyboardSource.HELP, file=sys.stderr)
    print(f"teleop {session.label} from {args.source} at {options.rate:g} Hz", flush=True)
    stats = session.run()  # discards the recordings if it fails at once
    print(stats.summary())
    for warning in stats.warnings:
        print(f"retarget teleop: warning: {warning}", file=sys.stderr)
    for path in (args.record, args.record_input):
        if path:
            print(f"wrote {path} (statistics in {path}.stats.json)")
    if dataset is not None:
        print(f"wrote {dataset.output}: LeRobot dataset, 1 episode, {dataset.frames} frames")
    return 0


def _lerobot_sink(args: argparse.Namespace, session: TeleopSession) -> LeRobotSink:
    """The ``--record-lerobot`` sink of a one-hand session (its hands and arm)."""
    m, arm = session.mapping, session.arm
    return LeRobotSink(
        args.record_lerobot,
        m.slave.joint_names,
        m.master.joint_names,
        arm_names=arm.arm.joint_names if arm is not None else (),
        master=m.master.name,
        slave=m.slave.name,
        task=args.lerobot_task,
        arm=arm,
    )
