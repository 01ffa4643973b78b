"""The ``khepera-mj view`` command: an episode in dm_control's interactive viewer."""

from __future__ import annotations

import argparse
import os
import sys

from khepera_mj.cli_common import _controller, _scenario


def cmd_view(args: argparse.Namespace) -> int:
    from khepera_mj.viewer import check_display, view

    check_display()  # before the scenario is loaded and planned: fail fast
    scenario = _scenario(args.scenario, args.set)
    tracker = _controller("tracker", args.tracker)
    avoider = _controller("avoider", args.avoider)
    result = view(
        scenario,
        tracker=tracker,
        avoider=avoider,
        autopilot=not args.manual,
        seed=args.seed,
        duration_s=args.duration,
    )
    state = "reached the goal" if result["reached_goal"] else "did not reach the goal"
    print(f"{scenario.name}: {state} at t = {result['time_s']:.1f} s; window closed")
    sys.stdout.flush()
    sys.stderr.flush()
    # Exit now: with mujoco 4.0.1 under Mesa, the interpreter's native clean-up after a closed
    # viewer window can crash (SIGSEGV in no Python frame); everything is written by here.
    os._exit(0)
