"""``selscan model CLOUD``: model a cloud with GNG (or the NG baseline) and find its ROIs.

The pipeline of the paper's steps 2-3 on a cloud file: read it, normalise it isotropically
(zero mean, unit average variance), train the map, measure it, detect the regions of interest,
then report (one JSON object with ``--json``, a readable summary otherwise) and, with ``--out``,
write the map and the regions. Lengths on the command line (``--target-error``) and in every
report are in the cloud's own units (metres for selscan's scans).

Files written with ``--out DIR`` (atomically, each via a temporary file and a rename):

- ``map_nodes.ply``: the map's nodes in cloud units, with vertex properties ``error`` (the
  node's accumulated error) and ``roi_id`` (-1 outside every region);
- ``map_edges.npy``: the edges, an (E, 2) int64 array (``numpy.load``) of row indices into
  ``map_nodes.ply``, each pair ``i < j``;
- ``rois.json``: the threshold used and every region with its node ids, counts, box, centroid;
- ``roi_nodes.ply``: the nodes inside regions, with ``roi_id`` and ``node_id`` (the row in
  ``map_nodes.ply``);
- ``summary.json``: the ``--json`` object plus the stop reason, parameters, normalisation and
  convergence (``--adapt-epochs``: QE before and after in cloud units, epochs; else null).

Module imports stay light (numpy and the trainers load inside the handler) because
``controller.cli`` imports every command module to build its parser.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import re
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.commands._cloud_input import cli_message
from controller.errors import CliError
from controller.exit_codes import ExitCode

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from selscan.metrics import MapMetrics
    from selscan.neural_map import NeuralMap
    from selscan.normalize import Normalization
    from selscan.roi import RoiDetection

# Options that only one algorithm reads: passing them to the other one is an error, not a no-op.
_GNG_ONLY = (
    "lam",
    "a_max",
    "eps_b",
    "eps_n",
    "alpha",
    "decay",
    "max_nodes",
    "target_error",
    "adapt_epochs",
    "adapt_plateau",
)
# Convergence after growth (train_converged_gng's), not GNGParams fields.
_ADAPT = ("adapt_epochs", "adapt_plateau")
_NG_ONLY = ("nodes",)
_FLAG_OF = {
    "lam": "--lambda",
    "a_max": "--a-max",
    "eps_b": "--eps-b",
    "eps_n": "--eps-n",
    "alpha": "--alpha",
    "decay": "--decay",
    "max_nodes": "--max-nodes",
    "target_error": "--target-error",
    "adapt_epochs": "--adapt-epochs",
    "adapt_plateau": "--adapt-plateau",
    "nodes": "--nodes",
}
# Library parameter names (GNGParams, NGParams) as the operator typed them, for error messages.
_FLAG_OF_FIELD = {
    **{k: v for k, v in _FLAG_OF.items() if k != "decay"},
    "d": "--decay",
    "n_nodes": "--nodes",
    "max_signals": "--max-signals",
    "max_epochs": "--max-epochs",
}
_LEADING_FIELD = re.compile(r"^(\w+)(?= must|=)")


def _in_flag_terms(message: str) -> str:
    """A library message that opens with a parameter's field name, opened with its flag instead.

    ``GNGParams`` says ``lam must be ...``; the operator typed ``--lambda``.
    """
    found = _LEADING_FIELD.match(message)
    if found is None or found.group(1) not in _FLAG_OF_FIELD:
        return message
    return _FLAG_OF_FIELD[found.group(1)] + message[found.end() :]


# selscan.gng.GNGParams' defaults, repeated for --help so that building the parser does not
# import numba; tests/controller/test_cli_model.py checks that they agree.
GNG_DEFAULTS = {"lam": 3, "a_max": 20, "eps_b": 0.2, "eps_n": 0.006, "alpha": 0.5, "d": 0.995}


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``model`` subcommand."""
    p = subparsers.add_parser(
        "model",
        help="model a point cloud with GNG (or NG) and find its regions of interest",
        description=(
            "Train a Growing Neural Gas (or, with --algo ng, a fixed-size Neural Gas) on a "
            "normalised point cloud, report map size, quantisation error and training time, "
            "and detect the regions of interest (edges longer than the mean edge removed). "
            "Lengths are in the cloud's own units."
        ),
    )
    p.add_argument("cloud", metavar="CLOUD", help="point cloud: .ply, .pcd, .xyz, .csv or .txt")
    add_model_options(p)
    p.set_defaults(handler=handle)


def add_model_options(p: argparse.ArgumentParser) -> None:
    """The training, ROI and output options of ``selscan model``."""
    p.add_argument("--algo", choices=("gng", "ng"), default="gng", help="default: gng")
    gng = p.add_argument_group("Growing Neural Gas (defaults: the paper's lambda and a_max)")
    d = GNG_DEFAULTS
    gng.add_argument(
        "--lambda", dest="lam", type=int, metavar="N", help=f"signals per insertion ({d['lam']})"
    )
    gng.add_argument(
        "--a-max", dest="a_max", type=int, metavar="N", help=f"maximum edge age ({d['a_max']})"
    )
    gng.add_argument("--eps-b", type=float, metavar="F", help=f"winner step ({d['eps_b']})")
    gng.add_argument("--eps-n", type=float, metavar="F", help=f"neighbour step ({d['eps_n']})")
    gng.add_argument(
        "--alpha", type=float, metavar="F", help=f"error factor at an insertion ({d['alpha']})"
    )
    gng.add_argument(
        "--decay", type=float, metavar="F", help=f"error factor per signal, d ({d['d']})"
    )
    stop = p.add_argument_group("stopping (whichever comes first; default: one pass)")
    stop.add_argument("--max-nodes", type=int, metavar="N", help="stop at this map size (GNG)")
    stop.add_argument("--max-signals", type=int, metavar="N", help="stop after N signals")
    stop.add_argument("--max-epochs", type=int, metavar="N", help="stop after N passes")
    stop.add_argument(
        "--target-error",
        type=float,
        metavar="E",
        help="stop at this mean quantisation error, in cloud units (GNG)",
    )
    conv = p.add_argument_group(
        "convergence after growth (GNG; default none: the paper's form, the grown map)"
    )
    conv.add_argument(
        "--adapt-epochs",
        type=int,
        metavar="N",
        help="then adapt without insertion for at most N passes ([gng] adapt_epochs; 0)",
    )
    conv.add_argument(
        "--adapt-plateau",
        type=float,
        metavar="F",
        help="stop adapting once a pass lowers the error by less than F, relative (0.01)",
    )
    ng = p.add_argument_group("Neural Gas")
    ng.add_argument("--nodes", type=int, metavar="N", help="NG map size (required for ng)")
    roi = p.add_argument_group("regions of interest")
    roi.add_argument(
        "--roi-factor",
        type=float,
        default=1.0,
        metavar="F",
        help="drop edges longer than F x the mean edge length (default 1.0, the paper's)",
    )
    roi.add_argument(
        "--min-roi-nodes",
        type=int,
        default=3,
        metavar="N",
        help="smallest region kept, in nodes (default 3)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--out", type=Path, metavar="DIR", help="write the map, ROIs and summary here")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--drop-nonfinite",
        action="store_true",
        help="drop rows with NaN or inf coordinates instead of refusing the cloud",
    )


@dataclass(frozen=True)
class ModelRun:
    """Everything one ``selscan model`` run computed."""

    cloud: str
    algo: str
    params: dict[str, Any]
    points: npt.NDArray[np.float64]
    dropped_nonfinite: int
    normalization: Normalization
    neural_map: NeuralMap
    metrics: MapMetrics
    rois: RoiDetection
    roi_factor: float
    min_roi_nodes: int

    def summary(self) -> dict[str, Any]:
        """The documented ``--json`` object: counts, error and coordinates in cloud units."""
        return {
            "algo": self.algo,
            "points": int(self.points.shape[0]),
            "map_size": self.metrics.map_size,
            "edges": self.metrics.edges,
            "quantization_error": self.metrics.quantization_error,
            "quantization_error_normalized": self.metrics.quantization_error_normalized,
            "train_seconds": self.metrics.train_seconds,
            "signals": self.metrics.signals,
            "rois": [region.to_dict() for region in self.rois.regions],
        }

    def details(self) -> dict[str, Any]:
        """The summary plus how it was made (``summary.json``)."""
        scale = float(self.normalization.scale[0])
        return {
            **self.summary(),
            "cloud": self.cloud,
            "dropped_nonfinite": self.dropped_nonfinite,
            "stop_reason": self.neural_map.stop_reason,
            "epochs": self.neural_map.epochs,
            "convergence": self._convergence(),
            "params": self.params,
            "normalization": {
                "mode": self.normalization.mode,
                "mean": [float(v) for v in self.normalization.mean],
                "scale": scale,
            },
            "roi_factor": self.roi_factor,
            "min_roi_nodes": self.min_roi_nodes,
            "roi_threshold": _finite_or_none(self.rois.threshold * scale),
            "mean_edge_length": _finite_or_none(self.rois.mean_edge_length * scale),
            "small_regions_dropped": self.rois.small_regions,
        }

    def _convergence(self) -> dict[str, float | int] | None:
        """QE before and after the adaptation (cloud units), its epochs; None without it."""
        record = self.neural_map.convergence
        if record is None:
            return None
        scale = float(self.normalization.scale[0])
        return {
            "quantization_error_grown": record.error_grown * scale,
            "quantization_error_converged": record.error_converged * scale,
            "adapt_epochs": record.epochs,
            "adapt_seconds": record.seconds,
        }


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: a map without edges has no mean edge length."""
    return value if math.isfinite(value) else None


def handle(args: argparse.Namespace) -> int:
    """Run ``selscan model``; bad input raises :class:`controller.errors.CliError`."""
    # lazy, here and below: numpy, numba (the trainers) and scipy cost ~1 s at start-up
    from selscan.cloud_io import CloudFormatError, read_cloud

    algo, options = training_options(args)
    _check_run_options(args)
    try:
        cloud = read_cloud(args.cloud, drop_nonfinite=args.drop_nonfinite)
    except CloudFormatError as err:
        raise CliError(cli_message(err), ExitCode.INPUT) from err
    run = run_model(
        str(args.cloud),
        cloud.points,
        algo,
        options,
        seed=args.seed,
        roi_factor=args.roi_factor,
        min_roi_nodes=args.min_roi_nodes,
        dropped_nonfinite=cloud.dropped_nonfinite,
    )
    written = write_outputs(run, args.out) if args.out is not None else []
    if args.json:
        sys.stdout.write(json.dumps(run.summary()) + "\n")
    else:
        print_summary(run, written)
    return int(ExitCode.OK)


def _check_run_options(args: argparse.Namespace) -> None:
    """Refuse bad seed and ROI options before the cloud is read and trained on."""
    if args.seed < 0:
        raise CliError(f"--seed must be a non-negative integer; got {args.seed}")
    if not args.roi_factor > 0.0:
        raise CliError(f"--roi-factor must be positive; got {args.roi_factor}")
    if args.min_roi_nodes < 2:
        raise CliError(f"--min-roi-nodes must be at least 2; got {args.min_roi_nodes}")


def training_options(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """The chosen algorithm and the options given for it (unset ones left to the defaults)."""
    given = {k: v for k, v in vars(args).items() if v is not None}
    foreign = _NG_ONLY if args.algo == "gng" else _GNG_ONLY
    wrong = [_FLAG_OF[k] for k in foreign if k in given]
    if wrong:
        raise CliError(f"{', '.join(wrong)} do(es) not apply to --algo {args.algo}")
    if args.algo == "ng" and "nodes" not in given:
        raise CliError("--algo ng needs --nodes N, the map size")
    keys = (*_GNG_ONLY, *_NG_ONLY, "max_signals", "max_epochs")
    if given.get("adapt_epochs", 0) < 0:
        raise CliError(
            f"--adapt-epochs must be a non-negative integer; got {given['adapt_epochs']}"
        )
    if not 0.0 <= given.get("adapt_plateau", 0.0) < 1.0:
        raise CliError(f"--adapt-plateau must lie in [0, 1); got {given['adapt_plateau']}")
    return args.algo, {k: given[k] for k in keys if k in given}


def run_model(
    cloud: str,
    points: npt.NDArray[np.float64],
    algo: str,
    options: dict[str, Any],
    *,
    seed: int,
    roi_factor: float = 1.0,
    min_roi_nodes: int = 3,
    dropped_nonfinite: int = 0,
) -> ModelRun:
    """Normalise, train, measure and detect regions: the shared path of ``model`` and ``demo``.

    Raises
    ------
    controller.errors.CliError
        Invalid parameters (USAGE) or a cloud that cannot be normalised (INPUT).
    """
    import numpy as np

    from selscan.gng import train_converged_gng, train_gng
    from selscan.metrics import map_metrics
    from selscan.neural_gas import train_ng
    from selscan.normalize import fit_normalization
    from selscan.quantization import nearest_nodes
    from selscan.roi import detect_regions

    try:
        # Coordinates near 1e154 overflow the variance: the ValueError below names that, so
        # numpy's RuntimeWarning would only repeat it, as a second, raw message.
        with np.errstate(over="ignore", invalid="ignore"):
            normalization = fit_normalization(points)
    except ValueError as err:
        raise CliError(f"{cloud}: {err}{_overflow_hint(points)}", ExitCode.INPUT) from err
    normalized = normalization.apply(points)
    adapt = {k: options[k] for k in _ADAPT if k in options}
    params = _make_params(
        algo, {k: v for k, v in options.items() if k not in _ADAPT}, normalization
    )
    rng = np.random.default_rng(seed)
    try:
        if algo == "gng" and adapt.get("adapt_epochs", 0) > 0:
            neural_map = train_converged_gng(
                normalized,
                params,
                rng,
                max_adapt_epochs=adapt["adapt_epochs"],
                plateau=adapt.get("adapt_plateau", 0.01),
            ).neural_map
        elif algo == "gng":
            neural_map = train_gng(normalized, params, rng)
        else:
            neural_map = train_ng(normalized, params, rng)
    except ValueError as err:  # parameters that do not fit this cloud (e.g. NG nodes > points)
        raise CliError(f"cannot train {algo} on {cloud}: {_in_flag_terms(str(err))}") from err
    winners = nearest_nodes(normalized, neural_map.nodes)
    metrics = map_metrics(neural_map, points, normalization, winners=winners)
    try:
        rois = detect_regions(
            neural_map,
            points,
            factor=roi_factor,
            min_nodes=min_roi_nodes,
            normalization=normalization,
            winners=winners,
        )
    except ValueError as err:
        raise CliError(f"invalid ROI option: {err}") from err
    return ModelRun(
        cloud,
        algo,
        {"seed": seed, **_jsonable(asdict(params)), **adapt},
        points,
        dropped_nonfinite,
        normalization,
        neural_map,
        metrics,
        rois,
        roi_factor,
        min_roi_nodes,
    )


def _overflow_hint(points: npt.NDArray[np.float64]) -> str:
    """Why a finite cloud has an infinite spread: its coordinates square past float range."""
    import numpy as np

    largest = float(np.max(np.abs(points))) if points.size else 0.0
    if not math.isfinite(largest) or largest < 1e150:
        return ""
    return (
        f" (coordinates up to {largest:.3g} overflow when squared: check the cloud's units, "
        "or scale it down)"
    )


def _make_params(algo: str, options: dict[str, Any], normalization: Normalization) -> Any:

    from selscan.gng import GNGParams
    from selscan.neural_gas import NGParams

    opts = dict(options)
    try:
        if algo == "gng":
            if "decay" in opts:
                opts["d"] = opts.pop("decay")
            if "target_error" in opts:  # cloud units in, normalised units for training
                target = opts["target_error"]
                if not target > 0.0:
                    raise ValueError(f"--target-error must be a positive number; got {target!r}")
                opts["target_error"] = float(normalization.unscale_length(target))
            return GNGParams(**opts)
        opts["n_nodes"] = opts.pop("nodes")
        return NGParams(**opts)
    except (TypeError, ValueError) as err:
        raise CliError(f"invalid {algo} parameter: {_in_flag_terms(str(err))}") from err


def _jsonable(params: dict[str, Any]) -> dict[str, Any]:
    return {
        k: v if isinstance(v, str | int | float | bool | None) else str(v)
        for k, v in params.items()
    }


def write_outputs(run: ModelRun, out_dir: Path) -> list[Path]:
    """Write the map, the regions and the summary into ``out_dir``; return the paths."""
    import numpy as np

    from selscan.cloud_io import write_cloud

    nodes = run.normalization.invert(run.neural_map.nodes)
    labels = run.rois.node_labels(run.neural_map.size)
    in_roi = np.flatnonzero(labels >= 0)
    paths = {
        name: out_dir / name
        for name in ("map_nodes.ply", "map_edges.npy", "rois.json", "roi_nodes.ply", "summary.json")
    }
    rois = {
        "units": "cloud",
        "roi_factor": run.roi_factor,
        "min_roi_nodes": run.min_roi_nodes,
        "threshold": _finite_or_none(run.rois.threshold * float(run.normalization.scale[0])),
        "regions": [{**r.to_dict(), "node_ids": r.node_ids.tolist()} for r in run.rois.regions],
    }
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_cloud(
            paths["map_nodes.ply"],
            nodes,
            {"error": run.neural_map.errors, "roi_id": labels.astype(np.int32)},
        )
        _atomic_bytes(paths["map_edges.npy"], _npy_bytes(run.neural_map.edges.astype(np.int64)))
        _atomic_bytes(paths["rois.json"], _json_bytes(rois))
        write_cloud(
            paths["roi_nodes.ply"],
            nodes[in_roi],
            {"roi_id": labels[in_roi].astype(np.int32), "node_id": in_roi.astype(np.int32)},
        )
        _atomic_bytes(paths["summary.json"], _json_bytes(run.details()))
    except OSError as err:
        raise CliError(
            f"cannot write to {out_dir}: {err.strerror or err}; choose another --out directory",
            ExitCode.STORAGE,
        ) from err
    return list(paths.values())


def _npy_bytes(array: npt.NDArray[Any]) -> bytes:
    import numpy as np

    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _json_bytes(obj: dict[str, Any]) -> bytes:
    return (json.dumps(obj, indent=2) + "\n").encode("utf-8")


def _atomic_bytes(path: Path, data: bytes) -> None:
    from selscan.cloud_io import atomic_open

    with atomic_open(path) as handle:
        handle.write(data)


def print_summary(run: ModelRun, written: list[Path]) -> None:
    """The human-readable report on stdout."""
    s = run.summary()
    scale = float(run.normalization.scale[0])
    dropped = f" ({run.dropped_nonfinite} non-finite rows dropped)" if run.dropped_nonfinite else ""
    print(f"cloud       {run.cloud}: {s['points']} points{dropped}")
    print(f"            normalised by mean {_xyz(run.normalization.mean)}, scale {scale:.4g}")
    print(f"algorithm   {run.algo}, stopped by {run.neural_map.stop_reason or 'end of data'}")
    print(f"map         {s['map_size']} nodes, {s['edges']} edges")
    print(
        f"error       {s['quantization_error']:.4g} (cloud units), "
        f"{s['quantization_error_normalized']:.4g} (normalised)"
    )
    print(f"training    {s['train_seconds']:.3f} s, {s['signals']} signals")
    conv = run._convergence()
    if conv is not None:
        print(
            f"converged   QE {conv['quantization_error_grown']:.4g} -> "
            f"{conv['quantization_error_converged']:.4g} (cloud units), "
            f"{conv['adapt_epochs']} epochs without insertion"
        )
    print(
        f"regions     {len(s['rois'])} (edges <= {run.rois.threshold * scale:.4g} = "
        f"{run.roi_factor:g} x mean edge; {run.rois.small_regions} under "
        f"{run.min_roi_nodes} nodes dropped)"
    )
    if s["rois"]:
        print(f"  {'id':>3} {'nodes':>6} {'points':>7}  {'centroid':<30} size")
        for r in s["rois"][:20]:
            size = [hi - lo for lo, hi in zip(r["bbox_min"], r["bbox_max"], strict=True)]
            print(
                f"  {r['id']:>3} {r['nodes']:>6} {r['points']:>7}  "
                f"{_xyz(r['centroid']):<30} {_xyz(size)}"
            )
        if len(s["rois"]) > 20:
            print(f"  ... {len(s['rois']) - 20} more (see --json or --out)")
    for path in written:
        print(f"wrote       {path}")


def _xyz(values: Any) -> str:
    return "(" + ", ".join(f"{float(v):.4g}" for v in values) + ")"
