"""Campaigns: many independent, seeded runs of one task on Dask distributed, results as JSON lines.

A campaign is a task, a list of :class:`Variation` (seed, ``--set`` parameters, extra ``run-tree``
arguments such as an error-model profile, a fault plan) and what to collect from each run. Each run
is a ``run-tree`` process (so exit codes, Ctrl-C and tracebacks are the user's), started by a Dask
worker (forked from the worker's fork server, :mod:`executive.campaign.forkserver`); results stream to a JSON-lines file as they finish, and a campaign started again on the same
file skips the variations it already holds (a killed campaign resumes where it stopped)::

    campaign = Campaign("tasks/line3.yaml", seeded_variations(seed=7, runs=40, only=["020812"]))
    results = run_campaign(campaign, "out/results.jsonl", workers=2)        # a LocalCluster
    results = run_campaign(campaign, "out/results.jsonl", scheduler="tcp://10.0.0.5:8786")

Command line (repeats of a task, one seed each)::

    python -m executive.campaign tasks/line3.yaml --runs 40 --seed 7 --results out.jsonl [--only CODE]
        [--set NAME=VALUE] [--arg=--some-run-tree-flag] [--workers N | --scheduler tcp://HOST:PORT]

A run's seed comes from the campaign seed and the run's index (:func:`run_seeds`), so the same campaign
seed gives the same runs on any cluster, in any order of completion.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from executive.campaign.forkserver import forkable, shared_server

__all__ = [
    "Campaign",
    "Collector",
    "Progress",
    "ONE_THREAD",
    "RUN_TIMEOUT_S",
    "RunFunction",
    "RunOutput",
    "TRACEBACK",
    "Variation",
    "collect_summary",
    "execute_variation",
    "failed",
    "iter_campaign",
    "main",
    "open_client",
    "read_results",
    "read_summary",
    "run_campaign",
    "run_environment",
    "run_process",
    "run_seeds",
    "run_tree_command",
    "run_tree_message",
    "run_variation",
    "seeded_variations",
]

RUN_TIMEOUT_S = 1800.0
TRACEBACK = "Traceback (most recent call last)"


@dataclass(frozen=True)
class Variation:
    """One run of a campaign.

    Attributes:
        key: unique within the campaign; the results file is keyed by it (resume skips known keys).
        seed: the run's seed (``run-tree --seed``).
        overrides: task parameters for this run (``--set NAME=VALUE``), e.g. thresholds.
        only: stations of the task table to run (``--only``); all when empty.
        args: further ``run-tree`` arguments, e.g. an error-model profile flag.
        faults: a ``faults/1`` document (``{"format": "faults/1", "faults": [...]}``) to inject.
        tags: carried unchanged into the result (what the variation stands for).
    """

    key: str
    seed: int
    overrides: Mapping[str, Any] = field(default_factory=dict)
    only: tuple[str, ...] = ()
    args: tuple[str, ...] = ()
    faults: Mapping[str, Any] | None = None
    tags: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class RunOutput:
    """What one ``run-tree`` process left behind, for a collector to read.

    Attributes:
        exit_code: the process's exit code (negative: killed by that signal; None: timed out).
        stdout, stderr: its console output.
        summary: the ``--summary-json`` document, or None when it wrote none.
        journal: the journal file (may not exist when the run never started).
        directory: the run's scratch directory.
        wall_s: wall time of the process.
    """

    exit_code: int | None
    stdout: str
    stderr: str
    summary: dict[str, Any] | None
    journal: Path
    directory: Path
    wall_s: float


Collector = Callable[[Variation, RunOutput], dict[str, Any]]
RunFunction = Callable[["Campaign", Variation, Path], dict[str, Any]]


def collect_summary(variation: Variation, output: RunOutput) -> dict[str, Any]:
    """The default collector: exit code, traceback seen, and the summary's per-station results."""
    summary = output.summary or {}
    return {
        "exit_code": output.exit_code,
        "traceback": TRACEBACK in output.stderr,
        "message": run_tree_message(output.stderr),
        "ok": summary.get("ok"),
        "stations": summary.get("stations"),
        "ticks": summary.get("ticks"),
        "sim_time_s": summary.get("sim_time_s"),
        "search_poses": (summary.get("search") or {}).get("poses"),
        "grid_poses": (summary.get("search") or {}).get("grid_poses"),
        "journal_bytes": output.journal.stat().st_size if output.journal.exists() else 0,
    }


def run_tree_message(stderr: str) -> str:
    """The last line ``run-tree`` itself printed on stderr (a fault, a halt, bad input), or ""."""
    lines = [line for line in stderr.splitlines() if line.startswith("run-tree:")]
    return lines[-1] if lines else ""


@dataclass(frozen=True)
class Campaign:
    """A task, its variations and what to keep from each run.

    Attributes:
        task: the task file.
        variations: the runs (keys unique).
        collect: ``collect(variation, output) -> dict`` kept per run (must be picklable: a module-level
            function); default :func:`collect_summary`.
        run: ``run(campaign, variation, directory) -> dict``, one run on a worker; default
            :func:`run_variation` (one ``run-tree`` process, then ``collect``). A fault campaign that
            kills and resumes runs gives its own.
        keep_files: keep each run's scratch directory (journal, summary, output) after collecting.
        summary_json: ask each run for ``--summary-json`` (costs a grid search for the baseline count).
        timeout_s: wall time after which a run process is killed.
        fork_runs: start each run process as a child of the worker's fork server, which has imported
            the job's code once (:mod:`executive.campaign.forkserver`: about 1.2 s less per run); False:
            a fresh interpreter per run. Either way every run is its own process.
    """

    task: str | Path
    variations: Sequence[Variation]
    collect: Collector = collect_summary
    run: RunFunction | None = None
    keep_files: bool = False
    summary_json: bool = True
    timeout_s: float = RUN_TIMEOUT_S
    fork_runs: bool = True

    def __post_init__(self) -> None:
        keys = [v.key for v in self.variations]
        duplicates = sorted({k for k in keys if keys.count(k) > 1})
        if duplicates:
            msg = f"campaign: expected unique variation keys, found duplicates {duplicates[:5]}"
            raise ValueError(msg)


def run_seeds(seed: int, count: int) -> list[int]:
    """``count`` run seeds drawn from the campaign ``seed`` (the same seed, the same runs)."""
    return [int(s) for s in np.random.default_rng(seed).integers(1, 2**31 - 1, size=count)]


def seeded_variations(seed: int, runs: int, *, overrides: Mapping[str, Any] | None = None,
                      only: Iterable[str] = (), args: Iterable[str] = (), prefix: str = "run") -> list[Variation]:
    """``runs`` repeats of the same settings, one seed each from the campaign ``seed``."""
    return [Variation(f"{prefix}-{index:05d}", s, dict(overrides or {}), tuple(only), tuple(args))
            for index, s in enumerate(run_seeds(seed, runs))]


# -- one run (on a worker) -------------------------------------------------------------------------

def run_tree_command(task: str | Path, variation: Variation, directory: Path, *, summary_json: bool = True,
                     resume: str | Path | None = None, journal: Path | None = None) -> list[str]:
    """The ``run-tree`` command line of a variation (its faults file written into ``directory``)."""
    command = [sys.executable, "-m", "executive.cli", str(task), "--seed", str(variation.seed),
               "--journal", str(journal or directory / "journal.jsonl")]
    if summary_json:
        command += ["--summary-json", str(directory / "summary.json")]
    for code in variation.only:
        command += ["--only", code]
    for name, value in variation.overrides.items():
        command += ["--set", f"{name}={json.dumps(value)}"]
    if variation.faults is not None:
        faults = directory / "faults.yaml"
        faults.write_text(yaml.safe_dump(dict(variation.faults), sort_keys=False))
        command += ["--faults", str(faults)]
    if resume is not None:
        command += ["--resume", str(resume)]
    return command + list(variation.args)


def run_process(command: Sequence[str], directory: Path, timeout_s: float = RUN_TIMEOUT_S,
                on_start: Callable[[subprocess.Popen], None] | None = None,
                fork: bool = False, usage: dict[str, float] | None = None) -> tuple[int | None, str, str, float]:
    """Run one process (cwd: the current one), output to files in ``directory``.

    ``on_start(process)`` may watch the running process (e.g. to signal it at some tick); the
    process is then waited for. ``fork``: a ``python -m`` command starts as a child of this worker's
    fork server (:mod:`executive.campaign.forkserver`) instead of a fresh interpreter. Returns (exit
    code or None on timeout, stdout, stderr, wall seconds). ``usage``: receives ``cpu_s``, the
    process's user and system CPU seconds (what a run costs on a loaded machine, where wall time is
    what the other processes leave it).
    """
    directory.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    children_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(directory / "stdout.txt", "w") as out, open(directory / "stderr.txt", "w") as err:
        if fork and forkable(command):
            process: Any = shared_server(run_environment()).start(command, directory / "stdout.txt",
                                                                  directory / "stderr.txt")
        else:
            process = subprocess.Popen(list(command), stdout=out, stderr=err, env=run_environment())
        try:
            if on_start is not None:
                on_start(process)
            code: int | None = process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            code = None
    wall = time.perf_counter() - started
    if usage is not None:
        if getattr(process, "cpu_s", None) is not None:  # a fork server's child: the server reaped it
            usage["cpu_s"] = float(process.cpu_s)
        else:  # a child of this process, reaped by the wait above
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            usage["cpu_s"] = (after.ru_utime - children_before.ru_utime) + (after.ru_stime - children_before.ru_stime)
    return code, (directory / "stdout.txt").read_text(), (directory / "stderr.txt").read_text(), wall


#: Thread pools of the libraries a run uses (OpenCV's parallel_for, OpenMP, the BLAS), held to one thread
#: per run: a campaign's parallelism is its runs, one per core. A run left to its defaults spreads its
#: image work over every core, so one worker already keeps two cores partly busy and a second worker
#: only contends with it (threads spinning on each other: system time, not work).
ONE_THREAD = {"OPENCV_FOR_THREADS_NUM": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run_environment() -> dict[str, str]:
    """The environment of a run process: this one's, with this package's root first on PYTHONPATH,
    so the run executes the same code as the worker that starts it (a checkout, not another install),
    and one thread per library pool (:data:`ONE_THREAD`) unless the caller's environment sets them."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])  # executive/campaign/runner.py -> the project root
    env["PYTHONPATH"] = os.pathsep.join([root, *[p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]])
    for name, value in ONE_THREAD.items():
        env.setdefault(name, value)
    return env


def read_summary(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def run_variation(campaign: Campaign, variation: Variation, directory: Path) -> dict[str, Any]:
    """One variation as a ``run-tree`` process, then the campaign's collector on what it left."""
    directory.mkdir(parents=True, exist_ok=True)
    command = run_tree_command(campaign.task, variation, directory, summary_json=campaign.summary_json)
    code, stdout, stderr, wall = run_process(command, directory, campaign.timeout_s, fork=campaign.fork_runs)
    output = RunOutput(code, stdout, stderr, read_summary(directory / "summary.json"), directory / "journal.jsonl",
                       directory, wall)
    return campaign.collect(variation, output)


def execute_variation(campaign: Campaign, variation: Variation, scratch: str) -> dict[str, Any]:
    """The worker's task: one run, its result keyed and timed; an exception becomes an ``error`` field."""
    directory = Path(scratch) / variation.key
    started, cpu_started = time.perf_counter(), time.process_time()
    try:
        result = (campaign.run or run_variation)(campaign, variation, directory)
        error = None
    except Exception:  # a broken collector must not end the campaign: record it, go on
        result, error = {}, traceback.format_exc()
    finally:
        if not campaign.keep_files:
            shutil.rmtree(directory, ignore_errors=True)
    return {"key": variation.key, "seed": variation.seed, "tags": dict(variation.tags), **result,
            "error": error, "worker_wall_s": time.perf_counter() - started,
            "worker_cpu_s": time.process_time() - cpu_started}  # the worker's own: its run processes' are the run's


# -- the results file ------------------------------------------------------------------------------

def read_results(path: str | Path) -> list[dict[str, Any]]:
    """The results a campaign wrote so far (a line cut off by a kill is dropped)."""
    path = Path(path)
    if not path.exists():
        return []
    results = []
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if isinstance(record, dict) and "key" in record:
            results.append(record)
    return results


def failed(result: Mapping[str, Any]) -> bool:
    """A run whose worker task raised, that ended with a non-zero exit code, or that reports violations
    (a run function may keep its exit codes elsewhere and count what it checks in ``violations``)."""
    return result.get("error") is not None or result.get("exit_code", 0) != 0 or bool(result.get("violations"))


@dataclass
class Progress:
    """Done / total, failures and the ETA, printed one line per finished run."""

    total: int
    done: int = 0
    failures: int = 0
    stream: TextIO | None = None
    started: float = field(default_factory=time.perf_counter)
    fresh: int = 0

    def update(self, result: Mapping[str, Any], fresh: bool = True) -> None:
        self.done += 1
        self.fresh += fresh
        self.failures += failed(result)
        if self.stream is not None and fresh:
            print(self.line(), file=self.stream, flush=True)

    def eta_s(self) -> float | None:
        if not self.fresh:
            return None
        return (time.perf_counter() - self.started) / self.fresh * (self.total - self.done)

    def line(self) -> str:
        eta = self.eta_s()
        eta_text = "?" if eta is None else f"{eta / 60:.0f} min" if eta > 90 else f"{eta:.0f} s"
        return f"campaign: {self.done}/{self.total} done, {self.failures} not ok, ETA {eta_text}"


# -- running a campaign ----------------------------------------------------------------------------

def open_client(workers: int | None = None, scheduler: str | None = None) -> tuple[Any, Any]:
    """A Dask client: on ``scheduler`` (``tcp://HOST:PORT``), or on a new LocalCluster of ``workers``
    processes (default one per core), one thread each. Returns (client, cluster or None)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # an optional extra: say how to get it
        msg = "campaigns run on Dask distributed: pip install 'station-align[campaign]'"
        raise RuntimeError(msg) from None
    import dask

    # A loaded machine (a laptop running other work) can stall the scheduler's event loop for longer
    # than the default 30 s; a campaign would then lose its connection mid-way.
    dask.config.set({"distributed.comm.timeouts.connect": "180s", "distributed.comm.timeouts.tcp": "900s"})
    if scheduler is not None:
        return Client(scheduler), None
    # The scheduler's HTTP server on any free port (":0"): with None it takes 8787 and warns when another
    # campaign (or test suite) on the machine holds it.
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=50)  # CRITICAL only: a task's error reaches
    # the client as its future's exception; at ERROR, the workers' failed heartbeats to a scheduler that has
    # just closed printed two tracebacks at the end of a finished 1000-run campaign
    return Client(cluster), cluster


def iter_campaign(campaign: Campaign, results_path: str | Path, *, workers: int | None = None,
                  scheduler: str | None = None, scratch: str | Path | None = None,
                  progress: TextIO | None = sys.stderr, client: Any = None) -> Iterator[dict[str, Any]]:
    """Run the variations not yet in ``results_path`` and yield each result as it finishes (it is
    already written and flushed); the ones already there are yielded first.

    ``client``: a Dask client to use (left open); default one from :func:`open_client`.
    """
    from distributed import as_completed

    results_path = Path(results_path)
    results_path.parent.mkdir(parents=True, exist_ok=True)
    previous = {r["key"]: r for r in read_results(results_path)}
    if results_path.exists():  # drop a line cut off by a kill before appending to the file
        results_path.write_text("".join(json.dumps(r, default=float) + "\n" for r in previous.values()))
    wanted = {v.key for v in campaign.variations}
    todo = [v for v in campaign.variations if v.key not in previous]
    tracker = Progress(len(campaign.variations), stream=progress)
    for key, result in previous.items():
        if key in wanted:
            tracker.update(result, fresh=False)
            yield result
    if not todo:
        return
    if progress is not None and previous:
        print(f"campaign: resuming, {tracker.done} of {tracker.total} already in {results_path}", file=progress)
    scratch = Path(scratch or results_path.with_name(results_path.stem + ".runs"))
    scratch.mkdir(parents=True, exist_ok=True)
    own = client is None
    if own:
        client, cluster = open_client(workers, scheduler)
    try:
        # Each task carries the campaign without its variations: with them, every one of N tasks pickled
        # all N (a 1000-run campaign sent about a gigabyte through the scheduler and kept it in memory).
        runner = replace(campaign, variations=())
        futures = [client.submit(execute_variation, runner, v, str(scratch.resolve()), pure=False)
                   for v in todo]
        with results_path.open("a") as out:
            for future in as_completed(futures):
                result = future.result()
                out.write(json.dumps(result, default=float) + "\n")
                out.flush()
                tracker.update(result)
                yield result
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


def run_campaign(campaign: Campaign, results_path: str | Path, **options: Any) -> list[dict[str, Any]]:
    """Run a campaign to the end (see :func:`iter_campaign`); the results in variation order."""
    by_key = {r["key"]: r for r in iter_campaign(campaign, results_path, **options)}
    return [by_key[v.key] for v in campaign.variations if v.key in by_key]


# -- command line ------------------------------------------------------------------------------------

def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m executive.campaign",
                                     description="Seeded repeats of a task on Dask (results as JSON lines).")
    parser.add_argument("task", help="the task file")
    parser.add_argument("--runs", type=int, required=True, help="how many runs")
    parser.add_argument("--seed", type=int, default=0, help="the campaign seed (the runs' seeds come from it)")
    parser.add_argument("--results", required=True, help="the JSON-lines results file (resumed if it exists)")
    parser.add_argument("--only", action="append", default=[], help="run only this station (repeatable)")
    parser.add_argument("--set", action="append", default=[], dest="overrides", metavar="NAME=VALUE",
                        help="a task parameter for every run (YAML value)")
    parser.add_argument("--arg", action="append", default=[], dest="extra",
                        help="a further run-tree argument for every run (repeatable), e.g. --arg=--realtime")
    cluster = parser.add_mutually_exclusive_group()
    cluster.add_argument("--workers", type=int, help="LocalCluster processes (default: one per core)")
    cluster.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster")
    parser.add_argument("--keep-files", action="store_true", help="keep each run's journal and output")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs: expected at least 1, found {args.runs}")
    overrides = {}
    for item in args.overrides:
        name, sep, text = item.partition("=")
        if not sep or not name:
            parser.error(f"--set: expected NAME=VALUE, found {item!r}")
        overrides[name] = yaml.safe_load(text)
    campaign = Campaign(args.task, seeded_variations(args.seed, args.runs, overrides=overrides, only=args.only,
                                                     args=args.extra), keep_files=args.keep_files)
    results = run_campaign(campaign, args.results, workers=args.workers, scheduler=args.scheduler)
    bad = [r for r in results if failed(r)]
    print(f"campaign: {len(results)} runs, {len(results) - len(bad)} ok, {len(bad)} not ok; results in {args.results}")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
