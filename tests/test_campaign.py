"""Campaigns on Dask: a short campaign on a LocalCluster of 2 processes, resume, reproducibility."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from executive.campaign import Campaign, Variation, read_results, run_campaign, run_seeds, seeded_variations  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tasks" / "line3.yaml"
STATION = "020812"


def tiny_campaign(runs: int) -> Campaign:
    """``runs`` one-station runs of line 3 from campaign seed 5."""
    return Campaign(TASK, seeded_variations(5, runs, only=[STATION]))


@pytest.fixture(scope="module")
def first(tmp_path_factory) -> tuple[Path, list[dict]]:
    """Three runs on a LocalCluster of 2 worker processes."""
    path = tmp_path_factory.mktemp("campaign") / "results.jsonl"
    return path, run_campaign(tiny_campaign(3), path, workers=2, progress=None)


class TestCampaign:
    def test_every_run_is_one_result_line_with_its_seed(self, first):
        """Each variation ran once, its seed drawn from the campaign seed, and it aligned its station."""
        path, results = first
        lines = [json.loads(line) for line in path.read_text().splitlines()]
        assert sorted(r["key"] for r in lines) == ["run-00000", "run-00001", "run-00002"]
        assert [r["seed"] for r in results] == run_seeds(5, 3)
        for result in results:
            assert result["error"] is None
            assert result["exit_code"] == 0 and not result["traceback"]
            assert [s["code"] for s in result["stations"]] == [STATION]
            assert result["stations"][0]["aligned"]
            assert result["journal_bytes"] > 0

    def test_resume_runs_only_what_is_missing_and_reproduces_it(self, first, tmp_path):
        """A results file cut off mid-line by a kill: the whole lines are kept, the rest is run again,
        and a rerun with the same campaign seed gives the same result."""
        path, results = first
        partial = tmp_path / "results.jsonl"
        kept = dict(results[0], marker="from the killed campaign")
        partial.write_text(json.dumps(kept) + "\n" + json.dumps(results[1])[:57])
        assert [r["key"] for r in read_results(partial)] == ["run-00000"]
        resumed = run_campaign(tiny_campaign(2), partial, workers=2, progress=None)
        assert [r["key"] for r in resumed] == ["run-00000", "run-00001"]
        assert resumed[0]["marker"] == "from the killed campaign"  # not run again
        assert "marker" not in resumed[1]
        rerun, original = resumed[1]["stations"][0], results[1]["stations"][0]
        assert resumed[1]["seed"] == results[1]["seed"]
        assert resumed[1]["ticks"] == results[1]["ticks"]
        for key in ("residual_mm", "residual_deg", "true_lateral_mm", "true_error_deg"):
            assert rerun[key] == pytest.approx(original[key], rel=1e-9, abs=1e-12)
        assert len(read_results(partial)) == 2


class TestVariations:
    def test_seeds_come_from_the_campaign_seed(self):
        """The same campaign seed gives the same run seeds; another gives others."""
        assert run_seeds(5, 4) == run_seeds(5, 4)
        assert run_seeds(5, 4)[:2] == run_seeds(5, 2)
        assert run_seeds(5, 4) != run_seeds(6, 4)

    def test_duplicate_keys_are_refused(self):
        """Results are keyed by variation: two with one key cannot both be kept."""
        with pytest.raises(ValueError, match="unique variation keys.*'a'"):
            Campaign(TASK, [Variation("a", 1), Variation("a", 2)])


def test_run_processes_get_one_thread_per_library_pool(monkeypatch):
    """A run's OpenCV / OpenMP / BLAS pools are held to one thread (the campaign's parallelism is its
    runs), unless the caller's environment sets them."""
    from executive.campaign.runner import ONE_THREAD, run_environment

    monkeypatch.delenv("OPENCV_FOR_THREADS_NUM", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    env = run_environment()
    assert env["OPENCV_FOR_THREADS_NUM"] == "1" and set(ONE_THREAD) <= set(env)
    assert env["OMP_NUM_THREADS"] == "3"


def test_run_processes_import_this_checkout_first(monkeypatch):
    """The first PYTHONPATH entry of a run is the folder that holds this checkout's executive and skills
    packages (not the executive package itself), so a run executes the worker's code, not an install."""
    import executive
    import skills
    from executive.campaign.runner import run_environment

    monkeypatch.setenv("PYTHONPATH", "/elsewhere")
    first, *rest = run_environment()["PYTHONPATH"].split(os.pathsep)
    assert Path(first) == Path(executive.__file__).resolve().parents[1] == Path(skills.__file__).resolve().parents[1]
    assert rest == ["/elsewhere"]


def _quick_run(campaign: Campaign, variation: Variation, directory: Path) -> dict:
    """A run that starts no process: what a worker got for it."""
    return {"task": str(campaign.task), "seed_seen": variation.seed}


class _MeasuringClient:
    """A Dask client that records the pickled size of each task it is given."""

    def __init__(self, client) -> None:
        self.client, self.sizes = client, []

    def submit(self, function, *args, **kwargs):
        import pickle

        self.sizes.append(len(pickle.dumps((function, args))))
        return self.client.submit(function, *args, **kwargs)


def test_a_task_does_not_carry_the_whole_campaign(tmp_path):
    """What each run's task sends to a worker is its own variation, not all of them: a 1000-run campaign
    whose every task pickled all 1000 variations sent about a gigabyte through the scheduler."""
    from distributed import Client

    from executive.campaign.runner import iter_campaign

    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=":0") as client:
        sizes = {}
        for runs in (4, 400):
            variations = [Variation(f"v{i:04d}", i, tags={"plan": [{"kind": "occlusion", "tick": i}] * 3}) for i in range(runs)]
            measuring = _MeasuringClient(client)
            results = list(iter_campaign(Campaign(TASK, variations, run=_quick_run), tmp_path / f"r{runs}.jsonl",
                                         client=measuring, progress=None))
            assert sorted(r["seed_seen"] for r in results) == list(range(runs))
            sizes[runs] = max(measuring.sizes)
    assert sizes[400] < 1.1 * sizes[4], sizes


def test_a_campaign_beside_another_takes_no_fixed_port():
    """A second campaign on the machine (here: a socket on 8787, Dask's default) neither fails nor warns:
    the scheduler's HTTP server takes a free port."""
    import socket
    import warnings

    from executive.campaign.runner import open_client

    with socket.socket() as held:
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            held.bind(("", 8787))
        except OSError:
            pytest.skip("port 8787 is taken already: the case this test sets up")
        held.listen()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            client, cluster = open_client(workers=1)
            try:
                assert client.submit(sum, [1, 2]).result() == 3
            finally:
                client.close()
                cluster.close()
    assert not [w for w in caught if "8787" in str(w.message)]
