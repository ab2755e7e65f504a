"""The coarse stage in one pass and in two, as an operator's wide window shows them.

``selective_vs_uniform.py`` windows each object tightly (its extent plus two coarse steps), where
the rows between hold little background. This runs whole sessions (``start_session``, every
setting default but ``[coarse] two_pass`` and ``second_pass``, and no probe columns, so that one
pass and two passes with ``second_pass = "returns"`` plan the same regions) with an object in a
wider window, as an operator who
aims roughly would, on the emulated head's clock, and scores each merged model against the
scene's mesh (feature completeness at tau = 0.25 % D, as in ``selective_vs_uniform.py``).

Run ``python benchmarks/coarse_passes.py [--write]`` (about a minute); it prints a markdown
table, and with ``--write`` puts it in docs/results.md, "Coarse stage in two passes".
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from _results_doc import replace_section

from controller.config import validate_config
from controller.session import start_session
from selscan.cloud_io import read_cloud
from selscan.evaluation import GroundTruth, evaluate_cloud
from sim_device.scenes import build_scene
from sim_device.urlhandler import register_url_handler

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results.md"
SECTION = "## Coarse stage in two passes"
RES = 185.1428 / 3600
#: Coarse and fine steps of 20 and 5 head positions (1.03 and 0.26 deg): the fine step divides
#: the coarse one, so the coarse rows are shot at the fine pan step, as by default.
COARSE, FINE = 20 * RES, 5 * RES
TAU = 0.0025
#: (scene, pan, tilt): each object in a window about twice its extent.
CASES = (
    ("figurine", (-30.0, 30.0), (-20.0, 20.0)),
    ("chair", (-40.0, 40.0), (-30.0, 30.0)),
    ("door", (-40.0, 40.0), (-30.0, 30.0)),
)


#: The coarse stages compared: one pass, then two with each ``[coarse] second_pass``.
PASSES: tuple[tuple[str, bool, str], ...] = (
    ("1", False, "returns"),
    ("2, returns", True, "returns"),
    ("2, cues", True, "cues"),
)


def session(
    scene: str,
    pan: tuple[float, float],
    tilt: tuple[float, float],
    two: bool,
    second: str,
    out: Path,
) -> tuple[dict[str, Any], np.ndarray]:
    """One session's manifest and merged points."""
    # Without probe columns, so that the two passes are compared on the same regions (the
    # columns' own figures are in selective_vs_uniform.py's runs, docs/experiments.md).
    window = {
        "pan_deg": list(pan),
        "tilt_deg": list(tilt),
        "step_deg": COARSE,
        "two_pass": two,
        "second_pass": second,
        "probe_gaps": False,
    }
    config = validate_config(
        {
            "driver": {"url": f"scansim://?scene={scene}&noise=0.2,0&seed=7"},
            "coarse": window,
            "fine": {"step_deg": FINE},
            "output": {"dir": str(out)},
        }
    )
    outcome = start_session(config)
    if outcome.state != "done":
        raise RuntimeError(f"{scene}: the session ended {outcome.state}: {outcome.error}")
    manifest = json.loads((out / "manifest.json").read_text())
    return manifest, read_cloud(out / "merged.ply").points


Share = tuple[float, float, bool, float, float, float]


def table() -> tuple[list[str], list[Share]]:
    """One row per object and coarse stage; per object, two passes' coarse and session seconds
    (``returns``) as shares of one pass's, whether those two merged models have the same points
    and feature completeness, and the ``cues`` form's coarse and session seconds as shares of
    ``returns``' and its feature completeness less theirs."""
    lines = [
        "| object, window (pan x tilt deg) | passes | coarse rays | coarse s | session s "
        "| merged points | feature compl. % |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    shares: list[Share] = []
    with tempfile.TemporaryDirectory(prefix="selscan-passes-") as tmp:
        for scene, pan, tilt in CASES:
            seconds: list[tuple[float, float]] = []
            models: list[tuple[int, str]] = []
            scores: list[float] = []
            mesh = build_scene(scene)
            truth = GroundTruth(mesh.vertices, mesh.triangles, seed=0, max_samples=300_000)
            for label, two, second in PASSES:
                out = Path(tmp) / f"{scene}-{int(two)}-{second}"
                manifest, points = session(scene, pan, tilt, two, second, out)
                fc = 100 * evaluate_cloud(points, truth).at(TAU).feature_completeness
                coarse = manifest["stages"]["coarse"]
                seconds.append((coarse["device_seconds"], manifest["device_seconds"]))
                models.append((manifest["points_merged"], f"{fc:.1f}"))
                scores.append(fc)
                lines.append(
                    f"| {scene}, {pan[1] - pan[0]:g} x {tilt[1] - tilt[0]:g} | {label} "
                    f"| {coarse['rays']:,} | {coarse['device_seconds']:.1f} "
                    f"| {manifest['device_seconds']:.1f} | {manifest['points_merged']:,} "
                    f"| {fc:.1f} |"
                )
                print(lines[-1], file=sys.stderr, flush=True)
            (c1, s1), (c2, s2), (c3, s3) = seconds
            same = models[0] == models[1]
            shares.append((c2 / c1, s2 / s1, same, c3 / c2, s3 / s2, scores[2] - scores[1]))
    return lines, shares


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    args = parser.parse_args(argv)
    register_url_handler()
    began = time.perf_counter()
    lines, shares = table()
    print("\n".join(lines))
    coarse = [100 * s[0] for s in shares]
    whole = [100 * s[1] for s in shares]
    same = sum(s[2] for s in shares)
    cues_coarse = [100 * s[3] for s in shares]
    cues_whole = [100 * s[4] for s in shares]
    cues_fc = [s[5] for s in shares]
    says = (
        f"**What it says.** In two passes with the rows between wherever the first returned "
        f'(`second_pass = "returns"`) the coarse stage took {min(coarse):.0f}-'
        f"{max(coarse):.0f} % of its one-pass device seconds and the session "
        f"{min(whole):.0f}-{max(whole):.0f} %; the merged model kept its points and feature "
        f"completeness on {same} of {len(shares)} objects. Where a window holds background "
        "beside the object, the rows between skip it; on the tight windows of "
        "`selective_vs_uniform.py` the saving is smaller (docs/experiments.md, 'The coarse "
        "stage in two passes'). With the rows between only where the first pass's rows show "
        f'a cue (`"cues"`, the default) the coarse stage took {min(cues_coarse):.0f}-'
        f"{max(cues_coarse):.0f} % of the `returns` form's seconds and the session "
        f"{min(cues_whole):.0f}-{max(cues_whole):.0f} %, at {min(cues_fc):+.1f} to "
        f"{max(cues_fc):+.1f} points of feature completeness."
    )
    print(says)
    if args.write:
        intro = (
            f"Made by `python benchmarks/coarse_passes.py --write` "
            f"({time.perf_counter() - began:.0f} s on this machine). Whole sessions "
            "(`start_session`, every setting default but `[coarse] two_pass` and `second_pass`, "
            "and `probe_gaps = false` so that one pass and two with `returns` are planned on "
            "the same regions) on the emulated "
            "head, continuous serpentine at the top speed and the factory acceleration; coarse "
            f"{COARSE:.4g} deg, fine {FINE:.4g} deg (20 and 5 positions: the coarse rows are "
            "shot at the fine pan step), range noise 0.2 mm, seed 7; each object in a window "
            "about twice its extent, as an operator who aims roughly sets it. Coarse and session "
            "s: the head's clock. Feature completeness of the merged model at tau = 0.25 % D "
            "against the scene's mesh (300,000 samples).\n"
        )
        replace_section(RESULTS, SECTION, intro + "\n" + says + "\n\n" + "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
