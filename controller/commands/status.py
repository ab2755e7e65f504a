"""``selscan status DIR``: what a session directory holds and where it stands."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from controller.errors import CliError, SessionStorageError
from controller.exit_codes import ExitCode


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``status`` subcommand."""
    p = subparsers.add_parser(
        "status",
        help="show a session's state, progress and files",
        description="Read DIR's manifest and rasters (nothing is changed) and report them.",
    )
    p.add_argument("session_dir", type=Path, metavar="DIR", help="the session directory")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=handle)


def collect(session_dir: Path) -> dict[str, object]:
    """The status of a session: result keys plus the run history and raster progress.

    Points and ROIs are counted from the stored rasters and plans, not taken from the
    manifest's totals, which a run writes only when it ends (an interrupted one has none).
    Rasters are counted against the plan: the coarse scan and every window of the ROI plans
    stored so far. Damaged files are left out of the counts and named under ``damaged``; so is
    a done session's damaged or missing merged model (``rebuild`` is then true).
    """
    from controller.session_result import merged_damage, result_from_store
    from controller.store import SessionStore
    from controller.stored_counts import stored_counts

    store = SessionStore(session_dir)
    if not store.manifest_path.exists():
        store = SessionStore.open(session_dir)  # raises the "not a session" error
    manifest = store.read_manifest()
    counts = stored_counts(store)
    rasters = {r.name: {"rows_done": r.rows_done, "rows": r.rows} for r in counts.rasters}
    last_run = manifest.get("runs", [{}])[-1]
    result = result_from_store(store, manifest, counts)
    damaged = [str(err) for err in counts.damaged]
    bad_merged = merged_damage(store) if manifest.get("state") == "done" else None
    if bad_merged is not None:
        damaged.append(str(bad_merged))
        result["merged"] = None
    return {
        **result,
        "coarse_shots_deg": _coarse_shots_deg(store, manifest.get("grid")),
        "coarse_second_pass": counts.coarse_second_pass,
        "coarse_probes": counts.coarse_probes,
        "coarse_fill_rows": counts.coarse_second_pass - counts.coarse_probes,
        "coarse_rows_between": store.second_pass_rows_between(),
        "rays": counts.rays_coarse + counts.rays_fine,
        "runs": len(manifest.get("runs", [])),
        "last_error": last_run.get("error"),
        "device": manifest.get("device", {}).get("model"),
        "rasters_complete": counts.rasters_complete,
        "rasters_planned": max(counts.rasters_planned, len(rasters)),
        "rasters": rasters,
        "resumable": manifest.get("state") not in ("done",),
        "grid": manifest.get("grid"),
        "damaged": damaged,
        "rebuild": bad_merged is not None,
    }


def _coarse_shots_deg(store: Any, grid: Any) -> float | None:
    """The pan step the coarse raster was shot at, where it differs from the coarse grid's (its
    rows shot at the fine pan step; ``grid``: the manifest's, else the raster's row spacing, as
    a session recorded before the grid shot its rows); None otherwise, or if it is not begun or
    unreadable."""
    from controller.session_keys import RasterKey
    from controller.store import DamagedFileError

    if not store.raster_begun(RasterKey.COARSE):
        return None
    try:
        window = store.read_window(RasterKey.COARSE)
    except (DamagedFileError, OSError):
        return None  # counted as damaged with the raster's other files
    try:
        coarse = float(grid["coarse"]["pan_step_deg"])
    except (KeyError, TypeError, ValueError):
        coarse = window.tilt_step_deg
    if abs(window.pan_step_deg - coarse) < 1e-9:
        return None
    return float(window.pan_step_deg)


def _axis_steps(pan: float, tilt: float) -> str:
    return f"{pan:.6g} deg" if pan == tilt else f"pan {pan:.6g} / tilt {tilt:.6g} deg"


def grid_lines(grid: dict[str, Any], config: dict[str, Any]) -> list[str]:
    """The effective steps and coarse window (as the head scans them) beside the config's."""
    c, fine = grid["coarse"], config.get("fine", {})
    coarse_cfg = config.get("coarse", {})
    lines = [
        f"coarse      {_axis_steps(c['pan_step_deg'], c['tilt_step_deg'])} step "
        f"(config {coarse_cfg.get('step_deg', '?')}), pan {c['pan_deg'][0]:.6g}.."
        f"{c['pan_deg'][1]:.6g}, tilt {c['tilt_deg'][0]:.6g}..{c['tilt_deg'][1]:.6g} deg"
    ]
    step, ratio = fine.get("step_deg"), fine.get("level_step_ratio")
    for level, s in enumerate(grid["fine_steps"], start=1):
        nominal = step * ratio ** (level - 1) if step is not None and ratio is not None else "?"
        lines.append(
            f"fine L{level}     {_axis_steps(s['pan_deg'], s['tilt_deg'])} step "
            f"(config {nominal if isinstance(nominal, str) else f'{nominal:g}'})"
        )
    return lines


def handle(args: argparse.Namespace) -> int:
    """Print the status."""
    from controller.coarse_passes import rows_between_words
    from controller.store import SessionStore

    try:
        status = collect(args.session_dir)
    except SessionStorageError as err:
        raise CliError(str(err), ExitCode.INPUT) from err
    if args.json:
        print(json.dumps(status))
        return int(ExitCode.OK)
    rasters: dict[str, dict[str, int]] = status["rasters"]  # type: ignore[assignment]
    partial = [k for k, r in rasters.items() if r["rows_done"] < r["rows"]]
    print(f"session     {status['session_dir']}")
    print(f"state       {status['state']} after {status['runs']} run(s)")
    if status["last_error"]:
        print(f"last error  {status['last_error']}")
    print(f"device      {status['device'] or '(not connected yet)'}")
    if status["grid"]:
        config = SessionStore(args.session_dir).read_manifest().get("config", {})
        lines = grid_lines(status["grid"], config)  # type: ignore[arg-type]
        shots = status["coarse_shots_deg"]
        if shots is not None:  # under the coarse line
            lines.insert(1, f"            its rows shot every {shots:.6g} deg (dense rows)")
        if status["coarse_second_pass"]:
            probes = status["coarse_probes"]
            form = status["coarse_rows_between"]
            where = rows_between_words(form if isinstance(form, str) else None)
            lines.insert(
                1 + (shots is not None),
                f"            in two passes: every other row, then {status['coarse_fill_rows']} "
                f"raster(s) of the rows between {where}"
                + (f" and {probes} probe column(s) through its gaps" if probes else ""),
            )
        for line in lines:
            print(line)
    print(
        f"points      {status['points_coarse']} coarse + {status['points_fine']} fine, "
        f"{status['rois']} ROIs ({status['rays']} rays stored)"
    )
    print(
        f"rasters     {status['rasters_complete']} complete of {status['rasters_planned']} "
        f"planned ({len(rasters)} begun)"
    )
    for key in partial:
        print(f"  partial   {key}: {rasters[key]['rows_done']} of {rasters[key]['rows']} rows")
    for damage in status["damaged"]:  # type: ignore[attr-defined]
        print(f"damaged     {damage}")
    if status["merged"]:
        print(f"merged      {status['merged']}")
    elif status["rebuild"]:
        print(
            f"next        selscan resume {status['session_dir']} --rebuild (remakes the merged "
            "model from the stored rasters, no head needed)"
        )
    elif status["resumable"]:
        print(
            f"next        selscan resume {status['session_dir']} (add --device URL if the "
            "head's address changed)"
        )
    return int(ExitCode.OK)
