"""Mutation score of the code where a wrong line moves the arm or changes the result.

    python bench/mutation.py --json FILE [--only NAME[,NAME...]] [--max-children N] [--list]
    python bench/mutation.py --json FILE --rescore SAVED.json [SAVED.json ...]

For each module below, mutmut (``pip install -e .[mutation]``) changes one thing at a time (an
operator, a number, a comparison, a call's argument) and runs that module's own tests against the
change; a mutant the tests fail on is *killed*, one they pass is *survived*. Each module is mutated
in its own copy of the tree in a temporary folder (mutmut writes a ``mutants/`` folder and caches
there), never in the tree itself. Mutants that cannot change behaviour are listed, each with its
reason, in ``bench/mutation_equivalents.yaml`` and counted apart; the score is
killed / (killed + survived). A large module may be narrowed to the functions the score is about
(``Module.functions``): only their mutants are run and counted, and the JSON lists them. A mutant that no selected test runs counts as survived; a time-out
(mutmut stops a test run far slower than the unmutated one: an endless loop) counts as killed.

Modules run in the order listed (cheapest first); ``--only`` picks some. The table goes to the
console and the JSON to ``--json``; with each module its surviving mutants (name and diff), so the
next step is a test or an entry in the equivalents file.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import fnmatch
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parent.parent
EQUIVALENTS = ROOT / "bench" / "mutation_equivalents.yaml"
TARGET_SCORE = 0.90


@dataclass(frozen=True)
class Module:
    """A module to mutate and the tests that guard it (files, or ``file::Class`` node ids).

    ``functions`` narrows a large module to the code the issue is about: only the mutants of these
    functions (``name``, or ``Class.method``) are run and counted; empty means the whole file."""

    name: str
    source: str
    tests: tuple[str, ...]
    functions: tuple[str, ...] = ()

    def mutant_patterns(self) -> list[str]:
        """mutmut's names of the selected functions' mutants, as ``mutmut run`` takes them (fnmatch):
        ``pkg.mod.x_NAME__mutmut_*`` for a function, ``pkg.mod.xǁClassǁNAME__mutmut_*`` for a method."""
        dotted = self.source[:-3].replace("/", ".")
        patterns = []
        for function in self.functions:
            cls, _, name = function.rpartition(".")
            patterns.append(f"{dotted}.xǁ{cls}ǁ{name}__mutmut_*" if cls else f"{dotted}.x_{name}__mutmut_*")
        return patterns

    def selects(self, mutant: str) -> bool:
        patterns = self.mutant_patterns()
        return not patterns or any(fnmatch.fnmatchcase(mutant, pattern) for pattern in patterns)


JOINT_MOVE_UNITS = tuple(f"tests/test_joint_moves.py::{name}" for name in (
    "TestSimArmJointMoves", "TestJointPathChecks", "TestEnvelopeOnPaths", "TestApproachThatFollows", "TestStraightPathPlan",
    "TestJointPathRates", "TestArmModel"))

FAULT_UNITS = tuple(f"tests/test_faults.py::{name}" for name in (
    "TestYaml", "TestTriggers", "TestFaultyVision", "TestFaultyArm", "TestFaultyArmBlendedPath", "TestFaultyArmJointMoves", "TestFaultyVisionSurvey",
    "TestFaultyVisionLocate", "TestProxyTargetAndWrap", "TestFaultsInWords", "TestFaultRefusals", "TestFaultFileErrors",
    "TestSimulatedCell::test_faults_flip_the_cells_switches", "TestSimulatedCell::test_camera_faults_add_up_on_the_cells_switches",
    "TestSimulatedCell::test_other_robot_faults_use_the_same_switches_with_their_message"))

COARSE_PRIOR_UNITS = tuple(f"tests/test_coarse_prior.py::{name}" for name in (
    "test_the_cases_are_ambiguous_without_a_prior", "test_a_prior_near_the_right_pose_chooses_it",
    "test_a_prior_near_the_wrong_pose_is_refused", "test_a_prior_between_the_poses_settles_nothing",
    "test_measure_detection_takes_the_normal_prior_and_its_rotation_gate"))

#: The loader's checks of a tree's values: parameters (declared, bound, given to leaves and composites,
#: their ranges and types), ports, subtree arguments and unknown options, with the messages' wording.
LOADER_CHECKS = ("_value_problem", "_Loader.source_of", "_Loader.unknown_options", "_Loader.param_declarations",
                 "_Loader.bind", "_Loader.option_values", "_Loader.leaf", "_Loader.leaf_ports", "_Loader.args")

#: The station leaves' decisions: the fine servo's stop criterion (eq. 5, the aim, the resolution), its
#: quality gate and the frames it averages to pass it, the retreat's choice of waypoint, and the coarse
#: move's closer look (when, how far). Not update(): its settle and moves are being rewritten.
STATION_DECISIONS = ("LocalFineServo._meets", "LocalFineServo._limits", "LocalFineServo._stops", "LocalFineServo._gate",
                     "LocalFineServo._quality_problem", "LocalFineServo._frames_to_average",
                     "RetreatToWaypoint.initialise", "GlobalCoarseMove._beyond_step", "GlobalCoarseMove._look_closer")
STATION_TESTS = ("tests/test_retreat.py", "tests/test_servo_quality.py", "tests/test_servo_decisions.py",
                 *(f"tests/test_servo_countermeasures.py::{name}" for name in (
                     "test_lateral_aim_judges_the_tip_error_across_the_pin",
                     "test_a_holes_tighter_thresholds_do_not_tighten_the_frame_gate")))

#: The envelope's checks of what the arm is asked besides single moves: a blended path (its segments and
#: the corners the blend cuts) and the insertion's force mode and wrench limits.
SAFETY_UNITS = ("tests/test_safety.py", "tests/test_blend_path.py::TestSafety",
                *(f"tests/test_insert.py::TestInsertionOnTheSimulatedArm::{name}" for name in (
                    "test_a_push_at_or_above_the_limit_is_refused", "test_the_envelope_refuses_limits_beyond_the_sensor",
                    "test_the_wrench_check_names_the_limit")))

MODULES = (
    # With the residual's sigmas (the fine servo's frame averaging), tested in test_servo_averaging.py.
    Module("alignment", "skills/vision/alignment.py", ("tests/test_alignment.py", "tests/test_servo_averaging.py::TestResidualSigmas")),
    Module("motion", "skills/robot/motion.py", ("tests/test_motion.py",)),
    Module("safety", "skills/robot/safety.py", SAFETY_UNITS),
    Module("declarations", "executive/trees/declarations.py", ("tests/test_declarations.py", "tests/test_tree_loader.py")),
    # The quick ideal-dot tests first: a mutant they kill stops there, before the rendered frames.
    Module("decode", "skills/vision/decode.py", ("tests/test_decode_choices.py", "tests/test_decode.py")),
    # With the ambiguity cases of test_coarse_prior.py (not its coarse-move test: a whole cell for every mutant).
    Module("pose", "skills/vision/pose.py", ("tests/test_pose.py", "tests/test_pose_choices.py") + COARSE_PRIOR_UNITS),
    # test_faults.py but for its two whole-job runs (10 s each, for every mutant); the toy harness covers attach.
    Module("fault_latch", "executive/faults/injection.py", FAULT_UNITS),
    # The tree loader's checks (parameters, ranges, types, ports, references), not its whole file.
    Module("loader", "executive/trees/loader.py", ("tests/test_tree_loader.py", "tests/test_tree_checks.py"), LOADER_CHECKS),
    # The station leaves' decisions (stop criterion, quality gate, waypoint choice, closer look), against
    # their unit tests: not the countermeasures' or the closer look's whole-station runs (2-7 s each, which
    # took 20 s and more for every surviving closer-look mutant).
    Module("station_leaves", "executive/leaves/station.py", STATION_TESTS, STATION_DECISIONS),
    # The planning tests of test_joint_moves.py, not its whole-station runs (seconds each, for every mutant).
    Module("straight_path", "skills/robot/straight_path.py", JOINT_MOVE_UNITS),
    Module("joint_path", "skills/robot/joint_path.py", JOINT_MOVE_UNITS),
)

#: Copied beside the mutated packages: what the tests read (task files, trees, docs they check).
ALSO_COPY = ("tasks", "trees", "docs", "bench", "README.md", "CHANGELOG.md")


def status_of(exit_code: int | None) -> str:
    """killed, survived, timeout, not run: mutmut's exit-code table, folded into what the score needs."""
    from mutmut.stats import status_by_exit_code

    status = status_by_exit_code[exit_code]
    if status in ("killed", "caught by type check", "segfault"):
        return "killed"
    if status in ("survived", "no tests"):  # a line no selected test runs is not guarded
        return "survived"
    if status == "timeout":
        return "timeout"
    return status


def copy_tree(destination: Path) -> None:
    """The tree's files as they are now (tracked and new, not ignored), without .git."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            check=True, capture_output=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, destination / name)


def setup_cfg(module: Module) -> str:
    lines = ["[mutmut]", "source_paths =", "    skills", "    executive", "only_mutate =", f"    {module.source}",
             "also_copy ="]
    lines += [f"    {path}" for path in ALSO_COPY]
    # One process per test run (xdist off), quiet; the selected tests only.
    lines += ["pytest_add_cli_args =", "    -n", "    0", "    -q", "pytest_add_cli_args_test_selection ="]
    lines += [f"    {test}" for test in module.tests]
    return "\n".join(lines) + "\n"


def function_sources(mutated_file: Path) -> dict[str, str]:
    """Every function in mutmut's rewritten module by name (the original is ``NAME__mutmut_orig``,
    mutant N is ``NAME__mutmut_N``; methods are ``xǁClassǁmethod__mutmut_N``)."""
    text = mutated_file.read_text(encoding="utf-8")
    lines = text.splitlines()  # once: ast.get_source_segment splits the whole text on every call
    return {node.name: "\n".join(lines[node.lineno - 1:node.end_lineno]) for node in ast.walk(ast.parse(text))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "__mutmut_" in node.name}


def mutant_diff(sources: dict[str, str], name: str) -> str:
    """The changed lines of one mutant against the original function (``-`` old, ``+`` new)."""
    function = name.rsplit(".", 1)[-1]
    base, _, _ = function.rpartition("__mutmut_")
    original = sources.get(f"{base}__mutmut_orig", "").replace(f"{base}__mutmut_orig", base).splitlines()
    mutated = sources.get(function, "").replace(function, base).splitlines()
    lines = difflib.unified_diff(original, mutated, lineterm="", n=0)
    return "\n".join(line.rstrip() for line in lines if line[:1] in "+-" and not line.startswith(("+++", "---")))


def run_module(module: Module, equivalents: dict[str, str], max_children: int, keep: Path | None) -> dict[str, Any]:
    started = time.monotonic()
    scratch = Path(tempfile.mkdtemp(prefix=f"mutation-{module.name}-"))
    try:
        copy_tree(scratch)
        (scratch / "setup.cfg").write_text(setup_cfg(module), encoding="utf-8")
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        log = scratch / "mutmut.log"
        with log.open("w", encoding="utf-8") as out:
            # Its own process group: stopping the bench stops mutmut's workers too.
            command = [sys.executable, "-m", "mutmut", "run", "--max-children", str(max_children),
                       *module.mutant_patterns()]
            process = subprocess.Popen(command,
                                       cwd=scratch, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
            try:
                process.wait()
            finally:
                if process.poll() is None:
                    os.killpg(process.pid, signal.SIGTERM)
                    process.wait()
            done = process
        meta_path = scratch / "mutants" / (module.source + ".meta")
        if done.returncode != 0 or not meta_path.exists():
            tail = log.read_text(encoding="utf-8", errors="replace")[-2000:]
            return {"module": module.name, "source": module.source, "tests": list(module.tests),
                    "error": f"mutmut exited {done.returncode}: {tail}", "wall_s": round(time.monotonic() - started, 1)}
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        counts = {"killed": 0, "survived": 0, "equivalent": 0, "timeout": 0, "other": 0}
        survivors = []
        sources = function_sources(scratch / "mutants" / module.source)
        for name, exit_code in sorted(meta["exit_code_by_key"].items()):
            if not module.selects(name):
                continue
            status = status_of(exit_code)
            if status == "survived":
                survivors.append({"mutant": name, "diff": mutant_diff(sources, name)})
            counts[status if status in counts else "other"] += 1
        result = {"module": module.name, "source": module.source, "tests": list(module.tests),
                  **({"functions": list(module.functions)} if module.functions else {}), "max_children": max_children,
                  **counts,
                  "mutants": sum(counts.values()), "survivors": survivors, "equivalents": [],
                  "wall_s": round(time.monotonic() - started, 1)}
        return score(result, equivalents)
    finally:
        if keep is not None:
            shutil.copytree(scratch, keep / module.name, dirs_exist_ok=True)
        shutil.rmtree(scratch, ignore_errors=True)


def score(result: dict[str, Any], equivalents: dict[str, str]) -> dict[str, Any]:
    """Move the survivors listed as equivalent apart and compute the score (also for a saved result)."""
    result = dict(result)
    listed = result.get("survivors", []) + result.get("equivalents", [])
    result["survivors"], result["equivalents"] = [], []
    for mutant in listed:
        reason = equivalents.get(f"{mutant['mutant']}\n{mutant['diff']}")
        if reason is None:
            result["survivors"].append({"mutant": mutant["mutant"], "diff": mutant["diff"]})
        else:
            result["equivalents"].append({"mutant": mutant["mutant"], "diff": mutant["diff"], "reason": reason})
    result["survived"], result["equivalent"] = len(result["survivors"]), len(result["equivalents"])
    killed = result["killed"] + result["timeout"]
    judged = killed + result["survived"]
    result["score"] = round(killed / judged, 4) if judged else None
    result["meets_target"] = judged > 0 and killed / judged >= TARGET_SCORE
    return result


def merge_results(saved: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The modules of several saved results, one each: a later file's run of a module replaces an
    earlier one's; listed modules in the order of MODULES, then any others in the order first seen."""
    by_name: dict[str, dict[str, Any]] = {}
    for result in saved:
        for module in result["modules"]:
            by_name[module["module"]] = module
    order = [m.name for m in MODULES if m.name in by_name]
    order += [name for name in by_name if name not in order]
    return [by_name[name] for name in order]


def load_equivalents(path: Path = EQUIVALENTS) -> dict[str, str]:
    """``{mutant name + newline + diff: reason}``: a mutant counts as equivalent only while its diff is
    still the one the reason was written for (a changed line makes it a survivor to look at again)."""
    if not path.exists():
        return {}
    entries = yaml.safe_load(path.read_text(encoding="utf-8")) or []
    out = {}
    for index, entry in enumerate(entries):
        missing = {"mutant", "diff", "reason"} - set(entry)
        if missing or not str(entry["reason"]).strip():
            msg = f"{path}: entry {index}: expected keys mutant, diff and a non-empty reason, found {sorted(entry)}"
            raise SystemExit(msg)
        out[f"{entry['mutant']}\n{entry['diff'].rstrip()}"] = str(entry["reason"]).strip()
    return out


def table(results: list[dict[str, Any]]) -> str:
    rows = [f"{'module':<14} {'source':<34} {'killed':>6} {'survived':>8} {'equivalent':>10} {'score':>6}  target {TARGET_SCORE:.0%}"]
    for r in results:
        if "error" in r:
            rows.append(f"{r['module']:<14} {r['source']:<34} error: {r['error'].splitlines()[0] if r['error'] else ''}")
            continue
        score = "-" if r["score"] is None else f"{r['score']:.1%}"
        rows.append(f"{r['module']:<14} {r['source']:<34} {r['killed'] + r['timeout']:>6} {r['survived']:>8} {r['equivalent']:>10} "
                    f"{score:>6}  {'met' if r['meets_target'] else 'NOT met'}  ({r['wall_s']:.0f} s)")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="where to write the results (required unless --list)")
    parser.add_argument("--only", default="", help="comma-separated module names (default: all, in order)")
    parser.add_argument("--max-children", type=int, default=2, help="mutants tested at once (default 2)")
    parser.add_argument("--keep", type=Path, default=None, help="keep each module's scratch copy under this folder")
    parser.add_argument("--list", action="store_true", help="list the modules and their tests, run nothing")
    parser.add_argument("--rescore", type=Path, nargs="+", default=None, metavar="JSON",
                        help="run nothing: apply the equivalents file as it is now to saved results, write --json "
                             "(several files are merged: a module's latest run wins, modules in the order listed)")
    args = parser.parse_args(argv)
    if args.list:
        for m in MODULES:
            only = f"  (only {', '.join(m.functions)})" if m.functions else ""
            print(f"{m.name:<14} {m.source:<34} {' '.join(m.tests)}{only}")
        return 0
    if args.json is None:
        parser.error("--json FILE is required")
    wanted = [n for n in re.split(r"[,\s]+", args.only) if n]
    unknown = sorted(set(wanted) - {m.name for m in MODULES})
    if unknown:
        parser.error(f"unknown module(s) {unknown}; expected some of {[m.name for m in MODULES]}")
    try:
        import mutmut  # noqa: F401
    except ImportError:
        parser.error("mutmut is not installed: pip install -e .[mutation]")
    equivalents = load_equivalents()
    if args.rescore is not None:
        saved = merge_results([json.loads(path.read_text(encoding="utf-8")) for path in args.rescore])
        results = [m if "error" in m else score(m, equivalents) for m in saved
                   if not wanted or m["module"] in wanted]
        args.json.write_text(json.dumps({"target_score": TARGET_SCORE, "modules": results}, indent=2) + "\n", encoding="utf-8")
        print(table(results))
        return 0 if all(r.get("meets_target") for r in results) else 1
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # clean up (scratch copies, mutmut) when stopped
    results = []
    for module in MODULES:
        if wanted and module.name not in wanted:
            continue
        print(f"mutating {module.source} against {' '.join(module.tests)} ...", flush=True)
        results.append(run_module(module, equivalents, args.max_children, args.keep))
        args.json.write_text(json.dumps({"target_score": TARGET_SCORE, "modules": results}, indent=2) + "\n", encoding="utf-8")
    print(table(results))
    for r in results:
        for s in r.get("survivors", []):
            print(f"\nsurvived: {s['mutant']}\n{s['diff']}")
    return 0 if all(r.get("meets_target") for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
