"""``python -m skills.sim.catalogue TASK_OR_SCENE --seed N --out DIR``: the target catalogue of a simulated
scene, as the instrument would report it (one ``target/1`` file per station's target).

The dots are the ones the simulated teaching fixture gives (:meth:`skills.sim.fixture.SimFixture.measured_dots`:
the printed positions plus the instrument's small error, from the scene's error model and the seed), so a
real-cell teaching run against this scene's simulator (ur-sim-controller and camera streams) measures
what a simulated teaching run would. This is the simulator's side: it reads the truth.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skills import yamlsource
from skills.sim.cell import build_sim_cell
from skills.sim.fixture import SimFixture
from skills.vision.target_catalogue import MeasuredTarget, save_target
from skills.yamlsource import SourceError, Where

INSTRUMENT = "simulated photogrammetry (skills.sim.fixture.SimFixture.measured_dots)"


def scene_and_seed(path: str | Path) -> tuple[Path, int | None]:
    """The scene a task file's ``cell`` names and its seed, or a scene file itself (no seed)."""
    path = Path(path)
    data = yamlsource.load(path)
    if not isinstance(data, dict):
        raise SourceError(Where(str(path), 1, 1), f"expected a task (format: task/1) or a scene (format: scene/1), found {data!r}")
    if data.get("format") == "scene/1":
        return path, None
    cell = data.get("cell")
    if data.get("format") != "task/1" or not isinstance(cell, dict) or "scene" not in cell:
        raise SourceError(yamlsource.where_of(cell, data.where), "expected a task whose cell names a scene "
                          "(cell: {kind: sim, scene: FILE, seed: N}) or a scene file, found "
                          + (f"cell {dict(cell)!r}" if isinstance(cell, dict) else f"format {data.get('format')!r}"))
    seed = cell.get("seed")
    return path.parent / str(cell["scene"]), None if seed is None else int(seed)


def write_catalogue(scene: str | Path, seed: int, out: str | Path, date: str = "") -> list[Path]:
    """Write ``out/CODE.yaml`` for every station of ``scene`` measured with ``seed``; returns the files."""
    cell = build_sim_cell(scene, seed)
    fixture = SimFixture(cell, seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for station in cell.world.stations:
        code = station.code
        target = MeasuredTarget(code, fixture.dot_diameter_mm(code), fixture.measured_dots(code),
                                f"{INSTRUMENT}, scene {Path(scene).name}, seed {seed}", date)
        path = out / f"{code}.yaml"
        save_target(path, target)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m skills.sim.catalogue", description=__doc__.splitlines()[0])
    parser.add_argument("source", metavar="TASK_OR_SCENE", help="a task file with a simulated cell, or a scene file")
    parser.add_argument("--seed", type=int, help="the simulated cell's seed (default: the task's cell.seed, else 0)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the catalogue folder to write (created if missing)")
    args = parser.parse_args(argv)
    try:
        scene, task_seed = scene_and_seed(args.source)
        seed = args.seed if args.seed is not None else (task_seed or 0)
        written = write_catalogue(scene, seed, args.out)
    except (SourceError, ValueError, OSError) as error:
        print(f"skills.sim.catalogue: {error}", file=sys.stderr)
        return 2
    print(f"wrote {len(written)} targets to {args.out}: {', '.join(p.stem for p in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
