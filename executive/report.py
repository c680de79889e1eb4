"""The console report of a job (a Table 2 per station, then a summary) and its JSON summary."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from skills.vision.alignment import table2_row

HEADER = f"{'step':>4}  {'stage':<8}{'rx/deg':>9}{'ry/deg':>9}{'rz/deg':>9}{'X/mm':>10}{'Y/mm':>10}{'Z/mm':>10}"


def _number(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}"


def station_table(code: str, steps: list[dict]) -> str:
    """The paper's Table 2 for one station: the measured dT at each step (rotations X-Y-Z, see table2_row)."""
    lines = [f"station {code}", HEADER]
    for row in steps:
        rx, ry, rz, x, y, z = table2_row(np.asarray(row["dT"]))
        lines.append(f"{row['step']:>4}  {row['stage']:<8}{rx:9.3f}{ry:9.3f}{rz:9.3f}{x:10.3f}{y:10.3f}{z:10.3f}")
    return "\n".join(lines)


def station_summary(result: dict) -> str:
    if result["aligned"]:
        text = (f"  aligned after {result['fine_steps']} fine steps: residual {_number(result['residual_deg'])} deg, "
                f"{_number(result['residual_mm'])} mm (pin tip {_number(result.get('residual_tool_mm'))} mm)")
    else:
        text = f"  FAILED: {result['reason']}"
    if result.get("true_error_mm") is not None and result.get("residual_mm") is not None:
        text += (f"; true pin-to-hole error {_number(result['true_lateral_mm'])} mm lateral, "
                 f"{_number(result['true_tilt_deg'])} deg tilt ({_number(result['true_error_mm'])} mm, "
                 f"{_number(result['true_error_deg'])} deg in all), "
                 f"{'insertable' if result['insertable'] else 'NOT insertable'} (clearance {_number(result['clearance_mm'])} mm)")
    if result.get("sim_time_s") is not None:
        text += f"; {result['sim_time_s']:.1f} s"
    return text


def summary(results: list[dict], search: dict | None, grid_poses: int | None) -> dict:
    """The ``--summary-json`` document."""
    keys = ("code", "aligned", "fine_steps", "residual_deg", "residual_mm", "true_error_deg", "true_error_mm",
            "insertable", "sim_time_s")
    stations = [{key: result.get(key) for key in keys} | {k: v for k, v in result.items() if k not in keys} for result in results]
    return {
        "ok": bool(results) and all(r["aligned"] for r in results),
        "stations": stations,
        "search": {"poses": None if search is None else search["poses"], "grid_poses": grid_poses,
                   "codes_seen": None if search is None else search["codes_seen"]},
    }
