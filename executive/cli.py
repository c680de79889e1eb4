"""The ``run-tree`` command line.

::

    run-tree --check TASK.yaml              # validate task, trees, calibration, task table; exit 0 or 2
    run-tree --check-cell TASK.yaml [--robot ur://HOST]   # is the cell ready? robot, cameras, files; moves nothing
    run-tree --show-tree TASK.yaml          # print the expanded tree
    run-tree --render-tree FILE TASK.yaml   # write FILE.dot (and FILE.svg with graphviz)
    run-tree TASK.yaml [--seed N] [--realtime] [--log-format console|json] [--summary-json FILE]
             [--save-frames DIR] [--journal FILE]   # run the job (executive.run.job.run_job)
    run-tree TASK.yaml --resume JOURNAL     # continue a stopped job from its first station not completed
    run-tree TASK.yaml --operator FILE      # the operator's answers from FILE (a robot cell without a terminal)
    run-tree --replay JOURNAL [--tree FILE] [--every-tick]   # re-execute a journal (exit 0 identical, 1 not)

Exit codes: 0 ok, 1 a station failed, 2 bad input, 3 robot or camera fault, 130 interrupted (Ctrl-C:
the tree halted at the next tick, the arm braked to rest). Input problems are printed one per line
(file:line:column: ...), never as a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import sys
from collections.abc import Sequence


from executive.run.console import configure as configure_console
from executive.trees.display import render_tree, show_tree
from executive.run.preflight import check_run, operator_notes, scene_warnings
from executive.trees.prepare import prepare
from executive.trees.problems import Problem, TreeError, flag, print_problems
from skills import yamlsource
from skills.yamlsource import SourceError
from executive.trees.registry import load_plugins
from executive.trees.task import load_task, plain_data
from executive.journal.tolerance import DEFAULT as DEFAULT_TOLERANCE, Tolerance
from executive.run.exit_codes import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK


JOB_MODULE = "executive.run.job"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="run-tree",
        description="Run, check or show a behaviour-tree task (default: the simulated cell).",
        epilog="exit codes: 0 ok, 1 a station failed, 2 bad input, 3 robot or camera fault, 130 interrupted (Ctrl-C)")
    parser.add_argument("task", metavar="TASK.yaml", nargs="?", help="the task file (not with --replay)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true",
                      help="validate the task, its trees, calibration and task table, then exit")
    mode.add_argument("--show-tree", action="store_true", help="print the expanded tree and exit")
    mode.add_argument("--check-cell", action="store_true",
                      help="check the task's cell is ready (robot, cameras, files; nothing moves): exit 0, or 2 if any check fails")
    mode.add_argument("--render-tree", metavar="FILE", help="write the tree as FILE.dot (and FILE.svg)")
    parser.add_argument("--seed", type=int, help="seed everything (overrides the task's cell seed)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks to the wall clock")
    parser.add_argument("--log-format", choices=("console", "json"), default="console",
                        help="structlog output on stderr with -v (json: always on stderr, one object per line)")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="the structured log on stderr too (it always goes to the .log file beside the journal)")
    parser.add_argument("--summary-json", metavar="FILE", help="write the run's summary as JSON")
    parser.add_argument("--save-frames", metavar="DIR", help="save every captured frame as PNG")
    parser.add_argument("--journal", metavar="FILE", help="write the run journal (JSON lines)")
    parser.add_argument("--robot", metavar="ur://HOST", help="drive a UR arm through ur-rtde (default: the task's cell)")
    parser.add_argument("--only", metavar="CODE", action="append", default=[],
                        help="run only this station of the task table (repeatable)")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[], dest="overrides",
                        help="override a task parameter for this run, e.g. --set theta_deg=0.02 (YAML value)")
    parser.add_argument("--resume", metavar="JOURNAL", help="continue a stopped job: stations the journal "
                        "completed are skipped")
    parser.add_argument("--faults", metavar="FILE", help="inject the faults of a faults/1 YAML file")
    parser.add_argument("--operator", metavar="FILE", help="answer the operator's prompts from FILE, one line each as "
                        "they come (an empty line = Enter, s = skip the target, q = stop); read as it grows. "
                        "Default: the terminal on a robot cell, automatic answers on a simulated one")
    mode.add_argument("--skills", action="store_true",
                      help="list every leaf a tree can use, with its parameters and blackboard ports (no task)")
    mode.add_argument("--replay", metavar="JOURNAL", help="re-execute a journal against its recorded "
                      "observations and compare (no task argument)")
    parser.add_argument("--report", metavar="FILE.html",
                        help="write a self-contained HTML run report: after the run, or of JOURNAL given instead of a task")
    parser.add_argument("--export-mcap", metavar="FILE.mcap",
                        help="write the run's (or JOURNAL's) poses, frames, residuals and node statuses as MCAP (Foxglove schemas)")
    parser.add_argument("--frames", metavar="DIR",
                        help="with --report/--export-mcap JOURNAL: the frames that run saved (--save-frames DIR); "
                             "default: re-rendered in simulation")
    parser.add_argument("--tree", metavar="FILE", help="with --replay: replay against this edited tree (what-if)")
    parser.add_argument("--every-tick", action="store_true",
                        help="with --replay: re-execute every tick (no fast-forward through repeated waits)")
    parser.add_argument("--rtol", type=float, default=DEFAULT_TOLERANCE.rel, metavar="R",
                        help=f"with --replay: relative tolerance for floats (default {DEFAULT_TOLERANCE.rel:g})")
    parser.add_argument("--atol", type=float, default=DEFAULT_TOLERANCE.abs, metavar="A",
                        help=f"with --replay: absolute tolerance for floats, mm / rad / s (default {DEFAULT_TOLERANCE.abs:g})")
    parser.add_argument("--bit-exact", action="store_true",
                        help="with --replay: floats must match bit for bit (same machine and libraries)")
    return parser


def configure_logging(log_format: str, stream=None, verbose: bool = False) -> None:
    """Stage lines on stdout; the structured log to the journal's folder, and on stderr with -v or json."""
    configure_console(log_format, verbose=verbose, stream=stream)


def with_overrides(task, overrides: Sequence[str]):
    """The task with ``NAME=VALUE`` parameter overrides applied.

    A value is read as YAML (``0.02``, ``2e-2``, ``[0, 0, 70]``, ``pan``); loading the task's trees
    then checks it against the declaration of every parameter it feeds, and a problem names the
    ``--set`` that gave it. A name the task file does not list may set a parameter a tree declares
    (its default then gives way); a name no tree uses is a problem.
    """
    parameters = dict(task.parameters)
    sources = dict(task.parameter_sources)
    problems = []
    for item in overrides:
        name, sep, text = item.partition("=")
        origin = flag("--set", item)
        if not sep or not name:
            problems.append(Problem(origin, "", "bad --set", expected="NAME=VALUE", found=repr(item)))
            continue
        if not name.isidentifier():
            problems.append(Problem(origin, "", "bad --set name", expected="a parameter name (an identifier)",
                                    found=repr(name)))
            continue
        # A name the task file does not list is added: loading the trees then checks that a tree uses it
        # (a tree parameter such as the station tree's `attempts`), and names the closest one if not.
        try:
            parameters[name] = plain_data(yamlsource.loads(text, "--set")) if text.strip() else None
        except SourceError as error:
            problems.append(Problem(origin, "", "unreadable --set value", "a YAML value such as 0.02, pan or [0, 0, 70]",
                                    error.detail))
            continue
        if parameters[name] is None:
            problems.append(Problem(origin, "", "empty --set value", f"{name}=VALUE", repr(item)))
            continue
        sources[name] = origin
    if problems:
        raise TreeError(problems)
    return dataclasses.replace(task, parameters=parameters, parameter_sources=sources)


def is_journal(path: str) -> bool:
    """A journal by its name (``.jsonl``, ``.jsonl.gz``): ``--report``/``--export-mcap`` then read it, no run."""
    return path.endswith((".jsonl", ".jsonl.gz"))


def report_journal(journal: str, report: str | None, mcap: str | None, frames: str | None = None) -> int:
    """``run-tree --report FILE.html JOURNAL`` and ``run-tree --export-mcap FILE.mcap JOURNAL``."""
    from executive.journal import JournalError, read_journal

    try:
        recorded = read_journal(journal, repair=True)
        from executive.view.frames import journal_frames

        collector, note = journal_frames(recorded, frames)  # read or re-rendered once for both outputs
        if report:
            from executive.view.html import write_report

            write_report(recorded, report, collector, note)
        if mcap:
            from executive.view.mcap import export_mcap

            export_mcap(recorded, mcap, collector, note)
    except (JournalError, OSError) as error:
        print(f"run-tree: {journal}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ImportError as error:
        print(f"run-tree: {error.name or error} is missing: pip install 'station-align[report,mcap]'", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def missing_extras(args) -> str | None:
    """The optional package --report or --export-mcap needs and does not find (checked before a run)."""
    needed = (["jinja2", "matplotlib"] if args.report else []) + (["mcap"] if args.export_mcap else [])
    for name in needed:
        if importlib.util.find_spec(name) is None:
            return name
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Parse arguments and dispatch; returns the exit code (130 when interrupted before the tree runs:
    while the tree runs, Ctrl-C halts it at the next tick instead)."""
    try:
        return _dispatch(argv)
    except KeyboardInterrupt:
        print("run-tree: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _dispatch(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # argparse: --help (0) or a usage error (2)
        return int(stop.code or 0)
    configure_logging(args.log_format, verbose=args.verbose)
    load_plugins()
    if args.skills:
        from executive.trees.registry import REGISTRY

        for name in REGISTRY.names():
            print(REGISTRY.get(name).describe())
            print()
        return EXIT_OK
    if args.replay or args.tree or args.every_tick:
        if not args.replay or args.task:
            print("run-tree: --replay JOURNAL takes no task file; --tree and --every-tick go with --replay",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        from executive.run.replay import main as replay_main

        try:
            tolerance = Tolerance.exact() if args.bit_exact else Tolerance(args.rtol, args.atol)
        except ValueError as error:
            print(f"run-tree: --rtol / --atol: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return replay_main(args.replay, tree=args.tree, every_tick=args.every_tick, tolerance=tolerance)
    missing = missing_extras(args)
    if missing:
        print(f"run-tree: {missing} is missing for --report/--export-mcap: pip install 'station-align[report,mcap]'",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.task is not None and is_journal(args.task) and (args.report or args.export_mcap):
        return report_journal(args.task, args.report, args.export_mcap, args.frames)
    if args.task is None:
        print("run-tree: expected a task file (TASK.yaml), or --replay JOURNAL", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if args.check_cell:
            from executive.run.cell_check import check_cell  # late: it reaches the cell's robot and cameras

            return check_cell(with_overrides(load_task(args.task), args.overrides), robot=args.robot, seed=args.seed)
        if args.check or args.show_tree or args.render_tree:
            prepared = prepare(with_overrides(load_task(args.task), args.overrides))
            problems, _ = check_run(prepared, args, running=False)
            if problems:
                raise TreeError(problems)
            for warning in scene_warnings(prepared):
                print(f"run-tree: warning: {warning}", file=sys.stderr)
            if args.check:
                for note in operator_notes(prepared, args):
                    print(f"run-tree: note: {note}")
                nodes = len(prepared.tree.nodes)
                print(f"run-tree: {args.task}: ok ({nodes} nodes from {len(prepared.tree.files)} tree files)")
            elif args.show_tree:
                print(show_tree(prepared.tree.root))
            else:
                for path in render_tree(prepared.tree.root, args.render_tree):
                    print(f"run-tree: wrote {path}")
            return EXIT_OK
        task = with_overrides(load_task(args.task), args.overrides)
    except TreeError as error:
        print_problems(error, args.task)
        return EXIT_BAD_INPUT
    job = importlib.import_module(JOB_MODULE)  # late: --check and --show-tree need no cell
    collector, after_journal = None, None
    if args.report or args.export_mcap:
        from skills.vision.snapshots import SnapshotCollector  # late: cv2 is not needed to check a task

        collector = SnapshotCollector()  # the report's pictures, kept as the frames come

        def after_journal(journal_path):
            if args.report:
                from executive.view.html import write_report

                write_report(journal_path, args.report, collector)
            if args.export_mcap:
                from executive.view.mcap import export_mcap

                export_mcap(journal_path, args.export_mcap, collector)
    return int(job.run_job(task, args, frame_sink=collector, after_journal=after_journal))


if __name__ == "__main__":
    sys.exit(main())
