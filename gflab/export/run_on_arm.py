#!/usr/bin/env python3
"""Stream a gflab plan (plan.json next to this file) to a RealMan RM65-B with RealMan's Python SDK.

    python run_on_arm.py --dry-run              # print every call it would send; no SDK, no connection
    python run_on_arm.py --ip 192.168.1.18      # the real thing: read the safety notes below first

Needs only the standard library and RealMan's SDK (``pip install robotic-arm``, module ``Robotic_Arm``). What it
does, in order, and where it stops:

1. reads plan.json; a plan exported for inspection only (virtual robot base) is refused unless ``--dry-run``;
2. connects (``rm_create_robot_arm``), reads the controller's joint limits (``rm_get_joint_min_pos``,
   ``rm_get_joint_max_pos``) and speeds (``rm_get_joint_max_speed``) and refuses a plan outside them;
3. moves to the first pose slowly (``rm_movej`` at the plan's ``first_move.speed_percent``, blocking), reads the
   joints back (``rm_get_joint_degree``) and aborts unless each is within ``arrival_tolerance_deg`` of it;
4. asks for confirmation (type ``yes``);
5. opens the gripper, streams the joints with ``rm_movej_canfd`` every ``period_s`` (pausing at each gripper call),
   and stops the arm (``rm_set_arm_stop``) on Ctrl-C, on an SDK error, or when the stream falls more than
   ``max_lag_s`` behind its schedule.

Safety: run ``--dry-run`` first; keep the emergency stop within reach; clear the workspace; the first run on a new
setup at a low speed scale (``gflab export --speed-scale``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

PLAN_FILE = Path(__file__).resolve().with_name("plan.json")
#: Slack on the controller's limit checks, degrees and degrees per second (its values are float32).
LIMIT_SLACK_DEG = 1e-3


class Abort(Exception):
    """Stop here; the message says why."""


def load_plan(path: Path) -> dict:
    """plan.json as a dict, with the keys this script needs checked."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise Abort(f"{path}: cannot read the plan ({e})") from None
    for key in ("period_s", "stream", "gripper", "first_move", "arrival_tolerance_deg", "max_lag_s", "joint_names"):
        if key not in doc:
            raise Abort(f"{path}: not a gflab RealMan plan (missing {key!r})")
    if doc.get("format") != "realman":
        raise Abort(f"{path}: not a gflab RealMan plan (format {doc.get('format')!r})")
    return doc


def fmt(q: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:.4f}" for v in q) + "]"


def calls(plan: dict) -> list:
    """Every SDK call of a run, in order, as (name, args) tuples (what --dry-run prints)."""
    out: list = [("rm_movej", {"joint": plan["first_move"]["joints_deg"], "v": plan["first_move"]["speed_percent"],
                               "r": 0, "connect": 0, "block": 1})]
    before, after = gripper_events(plan)
    for i, q in enumerate(plan["stream"]["joints_deg"]):
        out += [(e["call"], dict(e["args"])) for e in before.get(i, [])]
        out.append(("rm_movej_canfd", {"joint": q, "follow": bool(plan.get("follow", False))}))
        out += [(e["call"], dict(e["args"])) for e in after.get(i, [])]
    return out


def gripper_events(plan: dict) -> tuple:
    """The plan's gripper calls by stream point: ({index: [calls before it]}, {index: [calls after it]})."""
    before: dict = {}
    after: dict = {}
    for e in plan["gripper"]:
        (before if e.get("when", "before") == "before" else after).setdefault(int(e["index"]), []).append(e)
    return before, after


def dry_run(plan: dict, echo: Callable[[str], None] = print) -> None:
    """Print the run without importing the SDK or connecting."""
    n = len(plan["stream"]["joints_deg"])
    echo(f"dry run: {n} rm_movej_canfd points every {plan['period_s'] * 1000:.0f} ms "
         f"({plan['stream']['t'][-1]:.2f} s), speed scale {plan.get('speed_scale')}, mounting {plan.get('mounting')}, "
         f"tcp {plan.get('tcp_offset_m')} m from the flange")
    if plan.get("inspection_only"):
        echo(f"WARNING: {plan.get('warning', 'inspection only')}")
    for name, args in calls(plan):
        if "joint" in args:
            rest = ", ".join(f"{k}={v}" for k, v in args.items() if k != "joint")
            echo(f"{name}({fmt(args['joint'])}, {rest})")
        else:
            echo(f"{name}({', '.join(f'{k}={v}' for k, v in args.items())})")
    echo("dry run: nothing was sent")


def check_controller_limits(plan: dict, lower: Sequence[float], upper: Sequence[float],
                            max_speed: Sequence[float]) -> None:
    """Refuse a plan outside the controller's joint limits (degrees) or joint speeds (degrees per second)."""
    names = plan["joint_names"]
    stream = plan["stream"]["joints_deg"]
    t = plan["stream"]["t"]
    n = len(names)
    if len(lower) < n or len(upper) < n or len(max_speed) < n:
        raise Abort(f"the controller reports limits for {min(len(lower), len(upper), len(max_speed))} joints, the "
                    f"plan has {n}")
    for i, q in enumerate(stream):
        for j in range(n):
            if not (lower[j] - LIMIT_SLACK_DEG <= q[j] <= upper[j] + LIMIT_SLACK_DEG):
                raise Abort(f"{names[j]} at {q[j]:.3f} deg (point {i}) is outside the controller's limits "
                            f"[{lower[j]:.3f}, {upper[j]:.3f}] deg; refusing the plan")
    for i in range(1, len(stream)):
        dt = t[i] - t[i - 1]
        for j in range(n):
            v = abs(stream[i][j] - stream[i - 1][j]) / dt
            if v > max_speed[j] + LIMIT_SLACK_DEG:
                raise Abort(f"{names[j]} moves at {v:.2f} deg/s (point {i}), over the controller's maximum "
                            f"{max_speed[j]:.2f} deg/s; refusing the plan")


def _ok(ret: Any, what: str) -> Any:
    """The value of an SDK (ret, value) pair or ret code; Abort unless ret is 0."""
    code, value = (ret if isinstance(ret, tuple) else (ret, None))
    if code != 0:
        raise Abort(f"{what} failed with SDK code {code}")
    return value


def run(plan: dict, ip: str, port: int, sdk: Any, clock: Any = time, ask: Callable[[str], str] = input,
        echo: Callable[[str], None] = print) -> None:
    """Connect and execute the plan (see the module docstring); ``sdk`` is ``Robotic_Arm.rm_robot_interface``."""
    n = len(plan["joint_names"])
    arm = sdk.RoboticArm(sdk.rm_thread_mode_e.RM_TRIPLE_MODE_E)
    handle = arm.rm_create_robot_arm(ip, port)
    if getattr(handle, "id", -1) == -1:
        raise Abort(f"cannot connect to the arm controller at {ip}:{port}")
    moving = False  # from the first motion command on, any failure stops the arm
    try:
        lower = _ok(arm.rm_get_joint_min_pos(), "rm_get_joint_min_pos")
        upper = _ok(arm.rm_get_joint_max_pos(), "rm_get_joint_max_pos")
        speed = _ok(arm.rm_get_joint_max_speed(), "rm_get_joint_max_speed")
        check_controller_limits(plan, lower, upper, speed)
        echo(f"controller limits ok ({n} joints); moving to the first pose at "
             f"{plan['first_move']['speed_percent']} % speed")

        first = plan["first_move"]["joints_deg"]
        moving = True
        _ok(arm.rm_movej(first, plan["first_move"]["speed_percent"], 0, 0, 1), "rm_movej to the first pose")
        now = _ok(arm.rm_get_joint_degree(), "rm_get_joint_degree")
        tol = float(plan["arrival_tolerance_deg"])
        err = max(abs(float(now[j]) - float(first[j])) for j in range(n))
        if err > tol:
            raise Abort(f"the arm is not at the first pose after rm_movej: joints {fmt(now[:n])} vs {fmt(first)} "
                        f"(largest difference {err:.3f} deg > {tol} deg)")
        echo(f"at the first pose (largest difference {err:.3f} deg)")

        period = float(plan["period_s"])
        stream = plan["stream"]["joints_deg"]
        answer = ask(f"Stream {len(stream)} points ({plan['stream']['t'][-1]:.1f} s) to the arm at {ip}? Emergency "
                     "stop within reach, workspace clear? Type yes: ")
        if answer.strip().lower() != "yes":
            raise Abort("not confirmed; nothing was streamed")

        before, after = gripper_events(plan)
        follow = bool(plan.get("follow", False))
        max_lag = float(plan["max_lag_s"])
        t0 = clock.monotonic()

        def gripper(calls: list) -> float:
            """Blocking gripper calls; returns the time they took (the plan dwells meanwhile)."""
            started = clock.monotonic()
            for ev in calls:
                _ok(getattr(arm, ev["call"])(**ev["args"]), f"{ev['call']} (gripper {ev['action']})")
            return clock.monotonic() - started

        for i, q in enumerate(stream):
            t0 += gripper(before.get(i, []))
            due = t0 + i * period
            lag = clock.monotonic() - due
            if lag > max_lag:
                raise Abort(f"the stream fell {lag * 1000:.0f} ms behind at point {i}")
            if lag < 0:
                clock.sleep(-lag)
            _ok(arm.rm_movej_canfd(q, follow), f"rm_movej_canfd at point {i}")
            t0 += gripper(after.get(i, []))
        moving = False
        echo(f"done: streamed {len(stream)} points")
    except BaseException:
        if moving:
            arm.rm_set_arm_stop()
            echo("arm stopped (rm_set_arm_stop)")
        raise
    finally:
        arm.rm_delete_robot_arm()


def main(argv: Optional[Sequence[str]] = None, sdk: Any = None, clock: Any = time,
         ask: Callable[[str], str] = input) -> int:
    ap = argparse.ArgumentParser(description="Stream a gflab plan to a RealMan arm (plan.json next to this script).")
    ap.add_argument("--ip", default="192.168.1.18", help="the arm controller's address (RealMan's default)")
    ap.add_argument("--port", type=int, default=8080, help="the controller's TCP port")
    ap.add_argument("--plan", type=Path, default=PLAN_FILE, help="the plan (default: plan.json next to this file)")
    ap.add_argument("--dry-run", action="store_true", help="print every call it would send; do not connect")
    args = ap.parse_args(argv)
    try:
        plan = load_plan(args.plan)
        if args.dry_run:
            dry_run(plan)
            return 0
        if plan.get("inspection_only"):
            raise Abort(f"{args.plan} was exported for inspection only (virtual robot base): refusing to connect; "
                        "only --dry-run works")
        if sdk is None:
            try:
                from Robotic_Arm import rm_robot_interface as sdk
            except ImportError as e:
                raise Abort(f"RealMan's SDK is not installed ({e}): pip install robotic-arm") from None
        run(plan, args.ip, args.port, sdk, clock=clock, ask=ask)
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Abort as e:
        print(f"run_on_arm: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
