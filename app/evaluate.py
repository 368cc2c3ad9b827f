"""``octonav evaluate``: compare a processed building with the ground truth of a synthetic one."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import laspy
import numpy as np
from rich.console import Console
from rich.table import Table

from app.constants import CLASS_NAMES, STOREY_DIMENSION, LeafClass
from app.errors import InvalidPointCloud, NotFound

#: classes scored per point
SCORED_CLASSES = (LeafClass.FLOOR, LeafClass.CEILING, LeafClass.WALL, LeafClass.STAIR, LeafClass.OBSTACLE)
#: classes that are both right on a landing between two flights
LANDING_CLASSES = (LeafClass.FLOOR, LeafClass.STAIR)
#: a found floor matches a true one within this height difference [m]
STOREY_MATCH_M = 0.25
#: a true flight counts as detected when at least this fraction of its points is labelled stair
FLIGHT_DETECTED_FRACTION = 0.5


@dataclass(frozen=True)
class ClassScore:
    name: str
    precision: float
    recall: float
    f1: float
    support: int


@dataclass(frozen=True)
class EvaluationReport:
    classes: tuple[ClassScore, ...]
    storeys_true: int
    storeys_found: int
    storeys_false: int
    flights_true: int
    flights_detected: int
    flight_stair_fraction: tuple[float, ...]
    storey_point_accuracy: float

    def f1(self, name: str) -> float:
        return next(score.f1 for score in self.classes if score.name == name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "classes": {
                s.name: {"precision": s.precision, "recall": s.recall, "f1": s.f1, "support": s.support}
                for s in self.classes
            },
            "storeys": {"true": self.storeys_true, "found": self.storeys_found, "false": self.storeys_false},
            "flights": {
                "true": self.flights_true,
                "detected": self.flights_detected,
                "stair_fraction": list(self.flight_stair_fraction),
            },
            "storey_point_accuracy": self.storey_point_accuracy,
        }


def class_scores(predicted: np.ndarray, truth: np.ndarray) -> tuple[ClassScore, ...]:
    """Per-class precision, recall and F1 over points.

    Parameters
    ----------
    predicted, truth : (n,) integer class codes

    Examples
    --------
    >>> s = class_scores(np.array([64, 64, 66]), np.array([64, 66, 66]))
    >>> [(x.name, round(x.f1, 2)) for x in s[:3]]
    [('floor', 0.67), ('ceiling', 0.0), ('wall', 0.67)]
    """
    scores = []
    for code in SCORED_CLASSES:
        pred_c, true_c = predicted == code, truth == code
        tp = int(np.count_nonzero(pred_c & true_c))
        n_pred, n_true = int(np.count_nonzero(pred_c)), int(np.count_nonzero(true_c))
        precision = tp / n_pred if n_pred else 0.0
        recall = tp / n_true if n_true else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        scores.append(ClassScore(CLASS_NAMES[int(code)], precision, recall, f1, n_true))
    return tuple(scores)


def evaluate_arrays(
    predicted_class: np.ndarray,
    predicted_storey: np.ndarray,
    found_floor_z: np.ndarray,
    truth: dict[str, np.ndarray],
) -> EvaluationReport:
    """Score per-point labels and storey floors against a synthetic building's truth arrays.

    Landing points (``truth["landing"]``) count as right when labelled floor or stair. ``found_floor_z``
    are the floor heights (input coordinates) of the storeys found, landings excluded.
    """
    true_class, true_storey, true_flight = truth["class"], truth["storey"], truth["flight"]
    if "landing" in truth:
        # docs/architecture.md: a landing may be labelled floor or stair (it is flagged either way)
        either = truth["landing"] & np.isin(predicted_class, LANDING_CLASSES)
        true_class = np.where(either, predicted_class, true_class)
    true_floor_z = np.asarray(truth["storey_floor_z"], dtype=np.float64)
    distance = np.abs(true_floor_z[:, None] - np.asarray(found_floor_z, dtype=np.float64)[None, :])
    matched_true = (
        (distance <= STOREY_MATCH_M).any(axis=1) if distance.size else np.zeros(len(true_floor_z), bool)
    )
    matched_found = (
        (distance <= STOREY_MATCH_M).any(axis=0) if distance.size else np.zeros(len(found_floor_z), bool)
    )
    flights = np.unique(true_flight[true_flight >= 0])
    stair = predicted_class == LeafClass.STAIR
    fractions = tuple(float(stair[true_flight == f].mean()) for f in flights)
    with_storey = true_storey >= 0
    accuracy = (
        float((predicted_storey[with_storey] == true_storey[with_storey]).mean())
        if with_storey.any()
        else 0.0
    )
    return EvaluationReport(
        classes=class_scores(predicted_class, true_class),
        storeys_true=len(true_floor_z),
        storeys_found=int(matched_true.sum()),
        storeys_false=int((~matched_found).sum()),
        flights_true=len(flights),
        flights_detected=sum(f >= FLIGHT_DETECTED_FRACTION for f in fractions),
        flight_stair_fraction=fractions,
        storey_point_accuracy=accuracy,
    )


def evaluate_dir(out_dir: Path, truth_path: Path) -> EvaluationReport:
    """Read ``labelled.laz`` + ``summary.json`` from ``out_dir`` and the truth sidecar, and score them."""
    labelled_path, summary_path = out_dir / "labelled.laz", out_dir / "summary.json"
    for path in (labelled_path, summary_path, truth_path):
        if not path.exists():
            raise NotFound(f"{path} does not exist (run 'octonav process' / 'octonav synth' first)")
    labelled = laspy.read(labelled_path)
    summary = json.loads(summary_path.read_text())
    with np.load(truth_path) as npz:
        truth = {key: npz[key] for key in npz.files}
    if len(truth["class"]) != len(labelled.points):
        raise InvalidPointCloud(
            f"{truth_path} has {len(truth['class'])} points but {labelled_path} has "
            f"{len(labelled.points)}: not the truth of this building"
        )
    found = np.array([s["floor_z"] for s in summary["storeys"] if not s["landing"]], dtype=np.float64)
    return evaluate_arrays(
        np.asarray(labelled.classification), np.asarray(labelled[STOREY_DIMENSION]), found, truth
    )


def print_report(report: EvaluationReport, console: Console) -> None:
    table = Table(title="per-point labels")
    for column in ("class", "precision", "recall", "F1", "true points"):
        table.add_column(column, justify="right")
    for s in report.classes:
        table.add_row(s.name, f"{s.precision:.3f}", f"{s.recall:.3f}", f"{s.f1:.3f}", str(s.support))
    console.print(table)
    console.print(
        f"storeys: {report.storeys_found}/{report.storeys_true} found, {report.storeys_false} false; "
        f"per-point storey accuracy {report.storey_point_accuracy:.3f}"
    )
    fractions = ", ".join(f"{f:.2f}" for f in report.flight_stair_fraction)
    console.print(
        f"stair flights: {report.flights_detected}/{report.flights_true} detected "
        f"(fraction of each flight's points labelled stair: {fractions or '-'})"
    )
