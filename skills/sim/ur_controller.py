"""``ur-sim-controller --host ADDR TASK.yaml``: a simulated UR controller for the task's simulated cell.

It lives with the simulated cell because it builds that cell's arm; the protocol itself
(``skills/robot/ursim/``) knows only the Arm interface.

The arm is built exactly as the direct simulation builds it (scene start pose, seed), so a job run
through ur-rtde sees the same arm; its true flange pose is published in output double registers 12-17.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from skills import yamlsource
from skills.sim.cell import build_sim_cell
from skills.robot.ursim.controller import ControllerSimulator
from skills.robot.ursim.faults import FaultSchedule, parse_fault


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ur-sim-controller", description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", help="task file whose cell (scene, seed) the simulated arm follows")
    parser.add_argument("--host", default="127.0.0.2", help="address to listen on (default 127.0.0.2)")
    parser.add_argument("--scene", help="scene file (instead of the task's cell.scene)")
    parser.add_argument("--seed", type=int, help="seed of the simulated arm (instead of the task's cell.seed)")
    parser.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    parser.add_argument("--cb3", action="store_true", help="report a CB3 controller (3.15, 125 Hz) instead of e-Series (5.11, 500 Hz)")
    parser.add_argument("--polyscope", metavar="VERSION", help="the PolyScope version to report, e.g. 5.9 or 3.14 (default 5.11, or 3.15 with --cb3)")
    parser.add_argument("--local-control", action="store_true", help="the pendant is in local control (remote control off)")
    parser.add_argument("--fieldbus", action="store_true", help="an enabled fieldbus owns input registers 0-23 (clients must use 24-47)")
    parser.add_argument("--speed-slider", type=float, default=100.0, metavar="PERCENT", help="the pendant's speed slider (1-100, default 100)")
    parser.add_argument("--payload", type=float, metavar="KG",
                        help="the installation's payload mass (default: the task's payload_kg, as on a cell set up for it; else 0)")
    parser.add_argument("--payload-cog", metavar="X,Y,Z",
                        help="the installation's payload centre of gravity, mm in the flange frame (default: the task's payload_cog_mm)")
    parser.add_argument("--no-truth", action="store_true", help="do not publish the true flange pose (registers 12-17): behave like any other controller")
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND@WHEN",
        help="schedule a fault: protective_stop, emergency_stop, power_off, drop_stream (sockets kept), close_stream (sockets closed), "
        "stall_motion, second_client or die (the process exits as if killed), "
        "@t=SECONDS (simulated) or @move=N[+SECONDS]; repeatable",
    )
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    return parser


def _cell_from_task(path: str) -> tuple[Path, int]:
    """The scene path and seed of a task file's ``cell: {kind: sim, scene, seed}``."""
    data = yamlsource.load(path)
    cell = data.get("cell") if isinstance(data, dict) else None
    if not isinstance(cell, dict) or "scene" not in cell:
        where = yamlsource.where_of(cell if cell is not None else data)
        msg = f"{where}: expected a 'cell' with a 'scene' (and 'seed') in the task file, found {cell!r}; or pass --scene"
        raise yamlsource.SourceError(msg)
    return Path(path).parent / str(cell["scene"]), int(cell.get("seed", 0))


def _installation_payload(args: argparse.Namespace) -> tuple[float, tuple[float, float, float]]:
    """The payload (kg, centre of gravity in m) the controller starts with: the options, else the task's."""
    parameters: Any = {}
    if args.task:
        data = yamlsource.load(args.task)
        if isinstance(data, dict) and isinstance(data.get("parameters"), dict):
            parameters = data["parameters"]
    mass = args.payload if args.payload is not None else float(parameters.get("payload_kg", 0.0))
    if args.payload_cog is not None:
        try:
            cog_mm = [float(v) for v in args.payload_cog.split(",")]
        except ValueError:
            cog_mm = []
        if len(cog_mm) != 3:
            msg = f"--payload-cog: expected X,Y,Z in mm such as 0,0,70, got {args.payload_cog!r}"
            raise ValueError(msg)
    else:
        cog_mm = [float(v) for v in parameters.get("payload_cog_mm", (0.0, 0.0, 0.0))]
    if not mass >= 0.0:
        msg = f"--payload: expected a mass >= 0 kg, got {mass}"
        raise ValueError(msg)
    return mass, (cog_mm[0] / 1000.0, cog_mm[1] / 1000.0, cog_mm[2] / 1000.0)


def build_simulator(args: argparse.Namespace) -> ControllerSimulator:

    scene, seed = (Path(args.scene), 0) if args.scene else _cell_from_task(args.task) if args.task else (None, 0)
    if args.seed is not None:
        seed = args.seed
    if scene is None:
        msg = "ur-sim-controller: give a TASK.yaml (or --scene FILE)"
        raise ValueError(msg)
    cell = build_sim_cell(scene, seed)
    version = (3, 15, 7, 0) if args.cb3 else (5, 11, 1, 108318)
    if args.polyscope:
        parts = [int(v) for v in args.polyscope.split(".")] if all(p.isdigit() for p in args.polyscope.split(".")) else []
        if not 2 <= len(parts) <= 4 or parts[0] not in (3, 5):
            msg = f"--polyscope: expected a version like 5.9 or 3.14.2, got {args.polyscope!r}"
            raise ValueError(msg)
        version = (*parts, *[0] * (4 - len(parts)))
    payload_kg, payload_cog_m = _installation_payload(args)
    options: dict[str, Any] = {"speedup": args.speedup, "controller_version": version, "speed_slider": args.speed_slider / 100.0,
                               "payload_kg": payload_kg, "payload_cog_m": payload_cog_m,
                               "publish_truth": not args.no_truth, "remote_control": not args.local_control, "fieldbus": args.fieldbus}
    return ControllerSimulator(cell.arm, cell.clock, args.host, **options)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="ur-sim-controller %(levelname)s %(message)s")
    try:
        faults = [parse_fault(text) for text in args.fault]
        simulator = build_simulator(args)
        simulator.add_hook(FaultSchedule(faults, simulator.clock.now()))
        simulator.start()
    except (ValueError, OSError, yamlsource.SourceError) as error:
        print(f"ur-sim-controller: {error}", file=sys.stderr)
        return 2
    done = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: done.set())
    ports = "RTDE 30004, script 30003, dashboard 29999"
    print(f"ur-sim-controller: listening on {args.host} ({ports}), speedup {args.speedup:g}", file=sys.stderr, flush=True)
    done.wait()
    simulator.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
