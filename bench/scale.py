"""Scale: line 100 cut to 3, 10, 30 and 100 stations; the campaign runner's speed-up on 2 workers; the
line's cycle time against the motion-time floor.

    python bench/scale.py --json FILE [--counts 3,10,30,100] [--campaign-runs 6]

Per station count (the first N stations of tasks/line100.yaml, ``--only``), each in a fresh process
so its peak memory is its own: ``search_poses`` (with the paper's 0.5 m grid count beside it),
``sim_time_s``, ``wall_s``, ``ticks``, ``us_per_tick_median`` (wall time of one tick, journaling
included), ``journal_bytes``, ``replay_speedup`` (run wall over replay wall, the replay measured
right after), ``memory_mb`` (peak RSS); the stations' ``true_lateral_mm_median``, ``true_tilt_deg_median``,
``mounted_lateral_mm_median``, ``mounted_tilt_deg_median`` (against the target as mounted on its hole),
``fit_rate`` (the pin fits, simulated truth) and ``expected_fit_rate`` (from the task's drawing).

Cycle time, from the journal of the largest run: each tick is moving (a move, straight or joint, is
under way), capturing (a camera was asked for a frame), computing (other calls) or settling (no call:
a wait on the clock). The motion-time floor is the time the same moves take at the task's speed and
acceleration limits (and the arm's angular and joint limits), rest to rest per move (a blended path's
segments each a move); a joint move's
joints are recovered from the plan the journal recorded for it (``joint_moves_not_replanned`` counts
the joint moves left out of the floor for want of one). ``cycle_over_motion_floor`` is the line's time
over that floor; ``motion_at_commanded_speeds_s`` is the same moves at the speeds the leaves asked for.
A capture costs what a real cell spends on it: the observation says when a real cell would have it
(exposure, the frame's transfer over USB3 and its detection: the rig's declared capture times) and the
leaf acts on it no sooner; those ticks count as capturing (exposure and transfer) and computing
(detection). The declared detection time per frame is printed beside the one measured in this run.

The targets of the line's cycle, named by the largest station count N: ``cycle_s_per_station_N``,
``cycle_over_motion_floor_N``, ``closer_look_rate_N`` (stations whose coarse move looked closer first),
``global_refused_rate_N`` (stations whose first global measurement at the start pose was refused),
``station_success_rate_N``, ``capture_s_charged_N`` (simulated seconds charged for captures).

``campaign_speedup_2_workers``: the same campaign of one-station runs on a LocalCluster of 1 and of 2
worker processes, side by side in this run: both clusters started and warmed up first, then the timed
campaigns alternate (1, 2, 1, 2: ``--campaign-repeats``), the ratio of the median walls (absolute times
and the load average printed). What keeps it below 2 is printed beside it: ``run_slowdown_2_workers``
(a run's median wall beside another run over alone: the machine) and ``busy_2_workers`` (the share of
the campaign's wall its workers spent in runs: the rest is the tail, one worker idle while the other
finishes, and the runner's own overhead). Re-measure it alone on a quiet machine with
``python bench/scale.py --json FILE --counts 3 --campaign-runs 8 --campaign-repeats 3``.
"""

from __future__ import annotations

import argparse
import io
import itertools
import json
import logging
import math
import resource
import subprocess
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TASK = ROOT / "tasks" / "line100.yaml"
ANGULAR_SPEED_RAD_S, ANGULAR_ACC_RAD_S2 = 1.0, 2.0  # SimArm's defaults (skills/robot/sim_arm.py)


# -- one station count, in its own process ------------------------------------------------------------

def station_errors(results: list[dict]) -> dict:
    """The stations' true errors (medians), against the target as mounted, and how many pins fit (simulated
    truth) and were expected to (the task's drawing): the accuracy at this many stations, at no extra cost."""
    def median(key: str) -> float | None:
        values = [float(r[key]) for r in results if r.get(key) is not None]
        return float(np.median(values)) if values else None

    known = [r for r in results if r.get("fits") is not None]
    drawn = [r for r in results if r.get("expected_fit") is not None]
    return {"true_lateral_mm_median": median("true_lateral_mm"), "mounted_lateral_mm_median": median("mounted_lateral_mm"),
            "true_tilt_deg_median": median("true_tilt_deg"), "mounted_tilt_deg_median": median("mounted_tilt_deg"),
            "fit_rate": float(np.mean([bool(r["fits"]) for r in known])) if known else None,
            "expected_fit_rate": float(np.mean([bool(r["expected_fit"]) for r in drawn])) if drawn else None}


def station_codes(count: int) -> list[str]:
    """The first ``count`` stations of line 100's task table."""
    from executive.trees.prepare import prepare
    from executive.trees.task import load_task

    return [item["code"] for item in prepare(load_task(TASK)).context["stations"]][:count]


def measure(count: int, seed: int, scratch: Path) -> dict:
    """Run the first ``count`` stations, journaled, time each tick, replay the journal."""
    import py_trees
    import structlog

    from executive.run import job
    from executive.trees.registry import load_plugins
    from executive.run.replay import replay
    from executive.trees.task import load_task

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    load_plugins()
    task = load_task(TASK)
    codes = station_codes(count)
    journal = scratch / f"line100_{count}.jsonl"
    stamps: list[float] = []
    args = SimpleNamespace(seed=seed, realtime=False, summary_json=None, save_frames=None, journal=str(journal),
                           only=codes, robot=None, resume=None, faults=None)
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()), timed_detection() as detection_ms:
        run = job.execute(task, args, tick_hooks=(lambda runner, backends: stamps.append(time.perf_counter()),))
    results = job.station_results(run.prepared)
    storage = py_trees.blackboard.Blackboard.storage
    views = {code: list(storage.get(f"/station/{code}/coarse_views") or []) for code in codes}
    search = dict(py_trees.blackboard.Blackboard.storage.get("/search") or {})
    grid = job.baseline_grid_poses(run.prepared, seed)
    replayed = replay(journal)
    ticks = np.diff(stamps) * 1e6
    return {
        "stations": count,
        "aligned": sum(bool(r["aligned"]) for r in results),
        "failures": {r["code"]: r.get("reason") for r in results if not r["aligned"]},
        **station_errors(results),
        "search_poses": search.get("poses"),
        "grid_poses": grid,
        "sim_time_s": run.backends.values["clock"].now(),
        "wall_s": run.wall_s,
        "ticks": run.runner.tick_count,
        "us_per_tick_median": float(np.median(ticks)) if len(ticks) else None,
        "us_per_tick_mean": float(np.mean(ticks)) if len(ticks) else None,
        "journal_bytes": journal.stat().st_size,
        "replay_identical": bool(replayed.identical),
        "replay_wall_s": replayed.wall_s,
        "replay_speedup": run.wall_s / replayed.wall_s if replayed.wall_s > 0 else None,
        "memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "cycle": cycle_breakdown(journal, task),
        "journal": str(journal),
        # The coarse move's views: stations whose first global view (at the start pose) was refused, and
        # stations that looked closer before the coarse move.
        "global_refused": sum(bool(v) and not v[0]["found"] and bool(v[0]["refused"]) for v in views.values()),
        "closer_looks": sum(any(x["at"] == "closer" for x in v) for v in views.values()),
        "looks_aside": sum(any(x["at"] == "aside" for x in v) for v in views.values()),
        "coarse_first_views": {code: (v[0] if v else None) for code, v in views.items()},
        "detection_ms_measured": {name: float(np.median(ms)) if ms else None for name, ms in detection_ms.items()},
    }


class timed_detection:
    """Times what each vision call spends beside rendering its frame (detection, decoding, pose), per
    camera and call (``locate``: one target, what the coarse move and the servo wait for; ``survey``:
    every target in view, the search), in wall time and in CPU time (``... cpu``: the process's, all
    threads: what one free core would take, which a loaded machine's wall time overstates); the CPU
    figure is what the rig's declared detection time stands for (``skills/sim/rig.py``)."""

    def __enter__(self) -> dict[str, list[float]]:
        from skills.vision.service import VisionService

        self.times: dict[str, list[float]] = {}  # "camera call" -> ms per call
        self.saved = {name: getattr(VisionService, name) for name in ("_frame", "locate", "survey")}
        frame_s: list[float] = []
        saved, times = self.saved, self.times

        cpu_s: list[float] = []

        def _frame(service, camera):
            started, started_cpu = time.perf_counter(), time.process_time()
            try:
                return saved["_frame"](service, camera)
            finally:
                frame_s.append(time.perf_counter() - started)
                cpu_s.append(time.process_time() - started_cpu)

        def timed(name):
            def call(service, camera, *a, **k):
                frame_s.clear()
                cpu_s.clear()
                started, started_cpu = time.perf_counter(), time.process_time()
                result = saved[name](service, camera, *a, **k)
                times.setdefault(f"{camera} {name}", []).append(1000.0 * (time.perf_counter() - started - sum(frame_s)))
                times.setdefault(f"{camera} {name} cpu", []).append(1000.0 * (time.process_time() - started_cpu - sum(cpu_s)))
                return result
            return call

        VisionService._frame = _frame
        VisionService.locate = timed("locate")
        VisionService.survey = timed("survey")
        return self.times

    def __exit__(self, *exc) -> None:
        from skills.vision.service import VisionService

        for name, value in self.saved.items():
            setattr(VisionService, name, value)


# -- cycle time from a journal ------------------------------------------------------------------------

def trapezoid_s(distance: float, speed: float, acc: float) -> float:
    """Rest-to-rest time over ``distance`` at peak ``speed`` and ``acc``."""
    if distance <= 0:
        return 0.0
    if speed * speed / acc >= distance:  # a triangle: the speed is never reached
        return 2.0 * math.sqrt(distance / acc)
    return distance / speed + speed / acc


def linear_floor_s(F2B_from: np.ndarray, F2B_to: np.ndarray, speed_mm_s: float, acc_mm_s2: float) -> float:
    """A straight move at ``speed_mm_s`` and ``acc_mm_s2`` and the arm's angular limits, rest to rest."""
    from skills import geometry

    relative = geometry.invert(F2B_from) @ F2B_to
    return max(trapezoid_s(geometry.translation_norm(relative), speed_mm_s, acc_mm_s2),
               trapezoid_s(geometry.rotation_angle(relative), ANGULAR_SPEED_RAD_S, ANGULAR_ACC_RAD_S2))


def joint_floor_s(path, speed_mm_s: float, acc_mm_s2: float) -> float:
    """A joint move along ``path`` (a JointPath) with the flange held to ``speed_mm_s`` and ``acc_mm_s2``
    and the joints to their limits, rest to rest: the profile the simulated arm gives a movej."""
    rate, rate_acc = path.rates(speed_mm_s, acc_mm_s2)
    return trapezoid_s(1.0, rate, rate_acc) if math.isfinite(rate) else 0.0


def joint_path_of_plan(dh, plan: np.ndarray):
    """The joint path behind a recorded plan (``arm.plan_joint_move``: the flange at N + 1 samples of a
    move linear in the joints), or None when no pair of inverse-kinematics solutions explains it.

    The joints are not in the journal; the start and end solutions (and each joint's turn) are the
    pair whose straight joint interpolation gives the recorded samples, its span within the N * 0.05
    rad the plan's sample count allows.
    """
    from skills.robot.joint_path import MAX_SAMPLES, SAMPLE_RAD, JointPath
    from skills.robot.ur_kinematics import analytic_solutions, forward

    count = len(plan) - 1
    starts, _ = analytic_solutions(dh, plan[0])
    ends, _ = analytic_solutions(dh, plan[-1])
    bound = count * SAMPLE_RAD + 1e-9 if count < MAX_SAMPLES else math.inf
    fractions = np.linspace(0.0, 1.0, count + 1)
    best, best_error = None, 1.0  # mm: a candidate must give every sample within this
    for q_start in starts:
        for q_end in ends:
            wrapped = (q_end - q_start + math.pi) % (2.0 * math.pi) - math.pi
            turns = [[d + k * 2.0 * math.pi for k in (-1, 0, 1) if abs(d + k * 2.0 * math.pi) <= bound] for d in wrapped]
            for delta in itertools.product(*turns):
                delta = np.asarray(delta)
                if count < MAX_SAMPLES and math.ceil(np.max(np.abs(delta)) / SAMPLE_RAD - 1e-9) != count:
                    continue
                poses = forward(dh, q_start[None, :] + fractions[:, None] * delta[None, :])
                error = float(np.max(np.abs(poses[:, :3, 3] - plan[:, :3, 3])))
                if error < best_error:
                    best, best_error = JointPath(q_start, q_start + delta, plan), error
    return best


MOVES = ("arm.move_linear", "arm.move_joint", "arm.move_path")


#: The arm's force-mode calls (the insert step): their ticks count as inserting.
FORCE_CALLS = frozenset({"arm.tcp_force", "arm.force_mode", "arm.force_mode_stop", "arm.speed_linear", "arm.speed_stop",
                         "arm.zero_ft_sensor"})


def cycle_breakdown(journal_path: Path, task) -> dict:
    """Moving, settling, capturing, computing and inserting time over the run, and the motion-time floor.

    A tick counts as moving while any move (straight or joint) is under way, from the tick that
    commands it to the one whose ``done()`` reports it over. A capture counts as capturing from its
    call through its exposure and transfer, then as computing through its detection (the times the
    observation's ``ready_at`` charged, the leaf waiting for them); ``capture_s_charged`` sums them.
    A tick that reads the force sensor or drives force mode counts as inserting (force-controlled motion:
    no straight or joint move, so not in the motion floor).
    """
    from executive.journal import decode, read_journal
    from skills.robot.ur_kinematics import DHParameters

    from skills.sim.rig import default_rig

    journal = read_journal(journal_path)
    period = float(journal.header["tick_period_s"])
    rig = default_rig()  # the detection time each camera declares (the cell's rig is the default one)
    detection_s = {name: rig.capture_times(name).detection_s for name in ("global", "local")}
    waits: list[tuple[float, float]] = []  # (transferred_at, ready_at) of the captures being paid for
    charged_s = 0.0  # simulated seconds the captures were charged (exposure, transfer, detection)
    captures = 0
    pending: set[str] = set()
    shares = {"moving": 0, "settling": 0, "capturing": 0, "computing": 0, "inserting": 0}
    floors = {"arm.move_linear": 0.0, "arm.move_joint": 0.0}
    commanded_s = 0.0  # the same moves at the speeds the leaves asked for
    limits = (task.safety.max_speed_mm_s, task.safety.max_acc_mm_s2)
    dh, plan, not_replanned = None, None, 0
    current = None
    for record in journal.ticks:
        if record["tick"] <= 0:
            continue
        calls = record.get("calls", ())
        captured, moving = False, bool(pending)
        for call in calls:
            name = call.get("c", "")
            if name == "arm.dh_nominal" and "r" in call:
                dh = decode(call["r"])
            if name == "arm.plan_joint_move" and "r" in call:
                plan = np.asarray(decode(call["r"]), float)
            if name == "arm.F2B" and "r" in call:
                current = np.asarray(decode(call["r"]), float)
            if name in MOVES and "r" in call:
                target, speed, acc = (decode(a) for a in call["a"][:3])
                asked = (float(speed), float(acc))
                if name == "arm.move_path":
                    # A blended path counts in the floor as its segments, each rest to rest (the floor's
                    # definition): blending is one of the ways the line may come below it.
                    poses = [np.asarray(p, float) for p in target]
                    if current is not None:
                        for before, after in zip([current, *poses[:-1]], poses):
                            floors["arm.move_linear"] += linear_floor_s(before, after, *limits)
                            commanded_s += linear_floor_s(before, after, *asked)
                    target = poses[-1]
                target = np.asarray(target, float)
                if name == "arm.move_linear":
                    if current is not None:
                        floors[name] += linear_floor_s(current, target, *limits)
                        commanded_s += linear_floor_s(current, target, *asked)
                elif name == "arm.move_joint":
                    path = None
                    if plan is not None and np.allclose(plan[-1], target, atol=1e-3):
                        path = joint_path_of_plan(dh if dh is not None else DHParameters.ur10(), plan)
                    if path is None:
                        not_replanned += 1
                    else:
                        floors[name] += joint_floor_s(path, *limits)
                        commanded_s += joint_floor_s(path, *asked)
                    plan = None
                current = target
                pending.add(call["r"].get("id", ""))
                moving = True
            if name.endswith(".done") and call.get("r") is True:
                pending.discard(name.rsplit(".", 1)[0])
            if name.endswith(".result") and "r" in call:
                pending.discard(name.rsplit(".", 1)[0])
                current = np.asarray(decode(call["r"]).F2B_reported, float)
            if name.startswith("vision."):
                captured = True
                observation = decode(call["r"]) if "r" in call else None
                ready, exposed = getattr(observation, "ready_at", None), getattr(observation, "exposed_at", None)
                if ready is not None and exposed is not None:
                    captures += 1
                    charged_s += float(ready) - float(exposed)
                    waits.append((float(ready) - detection_s.get(observation.camera, 0.0), float(ready)))
        t = float(record.get("t") or 0.0)
        waits = [w for w in waits if t < w[1] - 1e-9]
        if captured or (waits and not moving and t < max(w[0] for w in waits) - 1e-9):
            # A capture takes its tick, even when the next move starts in it, and then the exposure and
            # the transfer its camera spends (the leaf waits for them: they are charged on the clock).
            shares["capturing"] += 1
        elif waits and not moving:  # the frame is on the host: its detection is charged
            shares["computing"] += 1
        elif moving:
            shares["moving"] += 1
        elif any(call.get("c", "") in FORCE_CALLS for call in calls):
            shares["inserting"] += 1
        elif calls:
            shares["computing"] += 1
        else:  # no call at all: a leaf waits on the clock (the settle after a move)
            shares["settling"] += 1
    total = sum(shares.values())
    floor_s = sum(floors.values())
    return {
        "line_s": total * period,
        "share": {k: v / total for k, v in shares.items()} if total else {},
        "motion_floor_s": floor_s,
        "motion_floor_linear_s": floors["arm.move_linear"],
        "motion_floor_joint_s": floors["arm.move_joint"],
        "joint_moves_not_replanned": not_replanned,
        "motion_at_commanded_speeds_s": commanded_s,
        "cycle_over_motion_floor": total * period / floor_s if floor_s > 0 else None,
        "captures": captures,
        "capture_s_charged": charged_s,
        "capturing_and_computing_s": (shares["capturing"] + shares["computing"]) * period,
    }


def declared_detection_ms() -> dict[str, float]:
    """The detection time per frame each camera of the rig declares (ms), charged on the simulated clock."""
    from skills.sim.rig import default_rig

    rig = default_rig()
    return {name: 1000.0 * rig.capture_times(name).detection_s for name in ("global", "local")}


# -- the campaign speed-up ------------------------------------------------------------------------------

def campaign_speedup(runs: int, scratch: Path, repeats: int = 2) -> dict:
    """The same campaign on a LocalCluster of 1 and of 2 worker processes, side by side.

    Both clusters are started first and warmed up (each worker imports the runner and runs one run
    of its own, not timed), then the timed campaigns alternate 1, 2, 1, 2 ... ``repeats`` times, so a
    change in the machine's load falls on both alike; the figure is the ratio of the medians. Each
    run is a ``run-tree`` process of one station of line 3 with one thread per library pool
    (``executive.campaign.runner.ONE_THREAD``).
    """
    import os
    import statistics

    from distributed import Client, LocalCluster

    from executive.campaign import Campaign, Variation, run_campaign, seeded_variations

    task = ROOT / "tasks" / "line3.yaml"
    variations = seeded_variations(9, runs, only=["020812"])
    walls: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}   # the share of the campaign's wall its workers spent in runs
    out: dict = {"runs": runs, "repeats": repeats, "load_before": os.getloadavg()}
    clusters = {w: LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40)
                for w in (1, 2)}
    clients = {w: Client(c) for w, c in clusters.items()}
    try:
        for workers, client in clients.items():  # warm-up: imports, the file cache, a first run per worker
            client.wait_for_workers(workers)
            warm = Campaign(task, [Variation(f"warm-{k}", 1000 + k, only=("020812",)) for k in range(workers)],
                            summary_json=False)
            path = scratch / f"campaign_warm_{workers}.jsonl"
            path.unlink(missing_ok=True)
            run_campaign(warm, path, client=client, progress=None)
        for repeat in range(repeats):
            for workers, client in clients.items():
                path = scratch / f"campaign_{workers}_{repeat}.jsonl"
                path.unlink(missing_ok=True)
                started = time.perf_counter()
                results = run_campaign(Campaign(task, variations, summary_json=False), path, client=client, progress=None)
                walls[workers].append(time.perf_counter() - started)
                out[f"ok_{workers}_workers"] = sum(r.get("exit_code") == 0 for r in results)
                out.setdefault(f"run_wall_s_{workers}_workers", []).extend(float(r["worker_wall_s"]) for r in results)
                busy[workers].append(sum(float(r["worker_wall_s"]) for r in results) / workers / walls[workers][-1])
    finally:
        for client in clients.values():
            client.close()
        for cluster in clusters.values():
            cluster.close()
    for workers in (1, 2):
        out[f"wall_s_{workers}_workers"] = statistics.median(walls[workers])
        out[f"walls_s_{workers}_workers"] = walls[workers]
        out[f"run_wall_s_{workers}_workers"] = statistics.median(out[f"run_wall_s_{workers}_workers"])
        out[f"busy_{workers}_workers"] = statistics.median(busy[workers])
    out["load_after"] = os.getloadavg()
    out["campaign_speedup_2_workers"] = out["wall_s_1_workers"] / out["wall_s_2_workers"]
    # What keeps it below 2: each run taking longer beside another (the machine: caches, memory, other
    # load), and workers idle while the other finishes the campaign's last run (the campaign's tail).
    out["run_slowdown_2_workers"] = out["run_wall_s_2_workers"] / out["run_wall_s_1_workers"]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", required=True, help="write the results here")
    parser.add_argument("--counts", default="3,10,30,100", help="station counts (default 3,10,30,100)")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--campaign-runs", type=int, default=8, help="one-station runs per campaign (default 8)")
    parser.add_argument("--campaign-repeats", type=int, default=2, help="timed campaigns per worker count (default 2)")
    parser.add_argument("--reuse", action="store_true",
                        help="reuse the per-count measurements a previous run left beside FILE (same seed)")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: measure one count, print JSON
    args = parser.parse_args()
    scratch = Path(args.json).resolve().parent / ".scale-bench"
    scratch.mkdir(parents=True, exist_ok=True)
    if args.one is not None:
        print(json.dumps(measure(args.one, args.seed, scratch), default=float))
        return 0
    started = time.perf_counter()
    rows = {}
    for count in (int(c) for c in args.counts.split(",")):
        cached = scratch / f"count_{count}_seed_{args.seed}.json"
        if args.reuse and cached.exists():
            rows[count] = json.loads(cached.read_text())
            if Path(rows[count].get("journal", "")).is_file():  # the cycle counted again, as this version counts it
                from executive.trees.task import load_task

                rows[count]["cycle"] = cycle_breakdown(Path(rows[count]["journal"]), load_task(TASK))
            print(f"{count} stations: reused {cached}", file=sys.stderr)
            continue
        done = subprocess.run([sys.executable, __file__, "--json", args.json, "--one", str(count), "--seed", str(args.seed)],
                              capture_output=True, text=True, check=False)
        if done.returncode != 0:
            print(done.stderr[-3000:], file=sys.stderr)
            return 1
        rows[count] = json.loads(done.stdout.strip().splitlines()[-1])
        cached.write_text(json.dumps(rows[count], default=float) + "\n")
        print(f"{count} stations: {rows[count]['aligned']} aligned, {rows[count]['wall_s']:.0f} s wall", file=sys.stderr)
    speed = campaign_speedup(args.campaign_runs, scratch, args.campaign_repeats) if args.campaign_runs > 0 else \
        {"campaign_speedup_2_workers": None, "runs": 0, "wall_s_1_workers": float("nan"), "wall_s_2_workers": float("nan")}
    first, last = min(rows), max(rows)
    document = {
        "per_count": {str(k): v for k, v in rows.items()},
        f"per_station_wall_ratio_{last}_vs_{first}": (rows[last]["wall_s"] / last) / (rows[first]["wall_s"] / first),
        f"station_success_rate_{last}": rows[last]["aligned"] / last,
        f"search_poses_{last}": rows[last]["search_poses"],
        f"grid_poses_{last}": rows[last]["grid_poses"],
        "campaign_speedup_2_workers": speed["campaign_speedup_2_workers"],
        "campaign": speed,
        "cycle": rows[last]["cycle"],
        "cycle_per_station_s": rows[last]["cycle"]["line_s"] / last,
        "cycle_over_motion_floor": rows[last]["cycle"]["cycle_over_motion_floor"],
        # The cycle targets (issue: line 100, realistic cell, capture costs charged), named by station count.
        f"cycle_s_per_station_{last}": rows[last]["cycle"]["line_s"] / last,
        f"cycle_over_motion_floor_{last}": rows[last]["cycle"]["cycle_over_motion_floor"],
        f"closer_look_rate_{last}": rows[last].get("closer_looks", 0) / last,
        f"global_refused_rate_{last}": rows[last].get("global_refused", 0) / last,
        f"capture_s_charged_{last}": rows[last]["cycle"].get("capture_s_charged"),
        "detection_ms_declared": declared_detection_ms(),
        "detection_ms_measured": rows[last].get("detection_ms_measured"),
        "load_average": [round(x, 2) for x in __import__("os").getloadavg()],
        "wall_s": time.perf_counter() - started,
    }
    keys = ("aligned", "true_lateral_mm_median", "mounted_lateral_mm_median", "fit_rate", "search_poses", "grid_poses",
            "sim_time_s", "wall_s", "ticks", "us_per_tick_median", "journal_bytes", "replay_speedup", "memory_mb")
    print(f"{'stations':<20}" + "".join(f"{k:>12}" for k in rows))
    for key in keys:
        digits = 3 if key.endswith(("_mm_median", "_rate")) else 1
        print(f"{key:<20}" + "".join(f"{rows[k].get(key):12.{digits}f}" if isinstance(rows[k].get(key), float)
                                     else f"{rows[k].get(key)!s:>12}" for k in rows))
    for key in (f"per_station_wall_ratio_{last}_vs_{first}", f"station_success_rate_{last}", "campaign_speedup_2_workers",
                f"cycle_s_per_station_{last}", f"cycle_over_motion_floor_{last}", f"closer_look_rate_{last}",
                f"global_refused_rate_{last}", f"capture_s_charged_{last}"):
        print(f"{key:<36}" + (f"{document[key]:10.3f}" if document[key] is not None else f"{'-':>10}"))
    share = rows[last]["cycle"]["share"]
    print("cycle shares: " + ", ".join(f"{k} {v:.0%}" for k, v in share.items()))
    cycle = rows[last]["cycle"]
    print(f"motion floor {cycle['motion_floor_s']:.1f} s (straight {cycle['motion_floor_linear_s']:.1f}, joint "
          f"{cycle['motion_floor_joint_s']:.1f}); the same moves at the commanded speeds "
          f"{cycle['motion_at_commanded_speeds_s']:.1f} s; joint moves not re-planned: {cycle['joint_moves_not_replanned']}")
    measured = document["detection_ms_measured"] or {}
    print("detection per frame, declared (the rig's, charged on the clock): "
          + ", ".join(f"{name} {ms:.1f} ms" for name, ms in document["detection_ms_declared"].items())
          + "; measured in this run (median per call, wall and CPU): "
          + (", ".join(f"{name} {ms:.1f} ms" for name, ms in sorted(measured.items()) if ms is not None) or "-")
          + f"; load average {document['load_average']}")
    failures = rows[last].get("failures") or {}
    print(f"{last} stations: {len(failures)} failed" + "".join(f"; {code}: {why}" for code, why in failures.items())
          + f"; journal {rows[last].get('journal')} (run-tree --report FILE.html JOURNAL: each station)")
    print(f"captures charged: {cycle['captures']} frames, {cycle['capture_s_charged']:.1f} s simulated "
          f"(capturing and computing ticks {cycle['capturing_and_computing_s']:.1f} s)")
    print(f"campaign: {speed['runs']} runs, median {speed['wall_s_1_workers']:.1f} s on 1 worker, "
          f"{speed['wall_s_2_workers']:.1f} s on 2 (each: {speed.get('walls_s_1_workers')}, {speed.get('walls_s_2_workers')}); "
          f"load average {speed.get('load_before')} before, {speed.get('load_after')} after")
    if speed["runs"]:
        print(f"campaign: a run takes {speed['run_slowdown_2_workers']:.2f} x as long beside another; workers busy "
              f"{speed['busy_2_workers']:.0%} of the 2-worker campaign ({speed['busy_1_workers']:.0%} on 1)")
    Path(args.json).write_text(json.dumps(document, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
