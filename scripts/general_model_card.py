#!/usr/bin/env python3
"""Write ``metrics.json`` and ``MODEL_CARD.md`` of models/general from the pipeline's results.

Called by ``scripts/train_general.sh`` as its last step; it reads the ``summary.json`` files
that ``lstm-planner evaluate`` wrote under ``<work>/eval/`` (the general model) and
``<work>/eval_baseline/`` (models/paper on the same maps and queries), the CAE and LSTM run
directories, and fills ``models/configs/general_card_template.md``. ``metrics.json`` holds
what :mod:`lstm_planner_core.models` compares to choose the default model::

    {"unseen": {...}, "baseline": {"model": ..., "unseen": {...}}, ...}

Usage: general_model_card.py --work runs/general --model models/general
       [--baseline models/paper] [--data data/general/dataset [...]] [--command "..."]
"""

from __future__ import annotations

import argparse
import csv
import json
import string
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "models" / "configs" / "general_card_template.md"
# evaluation name (its --out directory under eval/) -> summary.json key; each also with
# ATTEMPTS_SUFFIX: the same evaluation with several recall attempts (evaluate --attempts).
BASE_EVALS = {"unseen": "unseen", "unseen_varied": "unseen", "unseen_varied_anywhere":
              "unseen_anywhere", "table3_paper_maps": "table3", "perturb": "perturb"}
ATTEMPTS_SUFFIX = "_attempts"
EVALS = {**BASE_EVALS, **{name + ATTEMPTS_SUFFIX: key for name, key in BASE_EVALS.items()}}
SPREAD = ("map_count", "queries", "min_success_rate", "median_success_rate",
          "mean_success_rate", "pooled_success_rate")


def _read_summaries(eval_root: Path) -> dict[str, Any]:
    """Per evaluation name, its summary payload without the per-map rows (absent: skipped)."""
    out: dict[str, Any] = {}
    for name, key in EVALS.items():
        path = eval_root / name / "summary.json"
        if not path.is_file():
            continue
        payload = json.loads(path.read_text(encoding="utf-8")).get(key)
        if payload is None:
            continue
        if key == "perturb":
            out[name] = {"rows": payload["rows"], "map_index": payload.get("map_index")}
        else:
            out[name] = {k: payload[k] for k in SPREAD if k in payload}
        out[name]["attempts"] = payload.get("attempts", 1)
    return out


def _pct(value: Any) -> str:
    return "n/a" if not isinstance(value, (int, float)) else f"{100 * value:.2f}%"


def _spread_row(label: str, ours: dict[str, Any], base: dict[str, Any]) -> str:
    def cell(d: dict[str, Any]) -> str:
        if not d:
            return "not measured | | |"
        return (f"{_pct(d.get('min_success_rate'))} | {_pct(d.get('median_success_rate'))} | "
                f"{_pct(d.get('mean_success_rate'))} |")
    queries = ours.get("queries", "")
    maps = ours.get("map_count", "")
    return f"| {label} | {maps} | {queries} | {cell(ours)} {cell(base)}"


def _perturb_rows(perturb: dict[str, Any]) -> str:
    if not perturb:
        return "not measured"
    lines = ["| d [m] | collision rate | std over maps |", "|---|---|---|"]
    for r in perturb["rows"]:
        lines.append(f"| {r['max_shift_m']:.3f} | {_pct(r['collision_rate'])} | "
                     f"{_pct(r['collision_rate_std'])} |")
    return "\n".join(lines)


def _last_row(csv_path: Path) -> dict[str, str]:
    if not csv_path.is_file():
        return {}
    with open(csv_path, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    return rows[-1] if rows else {}


def _targets(ours: dict[str, Any], base: dict[str, Any], suffix: str = "") -> dict[str, Any]:
    """The issue's targets that the pipeline measures: value, target, met (None: unmeasured);
    of the evaluations named ``<name><suffix>``."""
    def get(d: dict[str, Any], *keys: str) -> float | None:
        for k in keys:
            d = d.get(k, {}) if isinstance(d, dict) else {}
        return d if isinstance(d, (int, float)) else None

    def perturb_at(d_m: float) -> float | None:
        for r in ours.get("perturb" + suffix, {}).get("rows", []):
            if abs(r["max_shift_m"] - d_m) < 1e-9:
                return float(r["collision_rate"])
        return None

    t3 = get(ours, "table3_paper_maps" + suffix, "mean_success_rate")
    t3_base = get(base, "table3_paper_maps" + suffix, "mean_success_rate")
    checks = {
        "unseen_same_generator_cs_cg_mean >= 0.95": (
            get(ours, "unseen_varied" + suffix, "mean_success_rate"), lambda v: v >= 0.95),
        "unseen_same_generator_cs_cg_queries >= 10000": (
            get(ours, "unseen_varied" + suffix, "queries"), lambda v: v >= 10_000),
        "unseen_same_generator_anywhere_mean >= 0.90": (
            get(ours, "unseen_varied_anywhere" + suffix, "mean_success_rate"),
            lambda v: v >= 0.90),
        "perturb_0.1m_collision <= 0.01": (perturb_at(0.1), lambda v: v <= 0.01),
        "perturb_0.2m_collision <= 0.05": (perturb_at(0.2), lambda v: v <= 0.05),
        "paper_maps_within_1_point_of_paper": (
            None if t3 is None or t3_base is None else t3 - t3_base, lambda v: v >= -0.01),
    }
    return {name: {"value": value, "met": None if value is None else bool(test(value))}
            for name, (value, test) in checks.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="the pipeline's run dir")
    parser.add_argument("--model", type=Path, required=True, help="models/general")
    parser.add_argument("--lstm-run", type=Path, default=None,
                        help="the LSTM run shipped (default: <work>/lstm)")
    parser.add_argument("--baseline", type=Path, default=Path("models/paper"))
    parser.add_argument("--data", type=Path, nargs="*", default=[],
                        help="the training datasets")
    parser.add_argument("--recipe", default="models/configs/general.yaml",
                        help="the recipe(s), as the card names them")
    parser.add_argument("--command", default="scripts/train_general.sh")
    args = parser.parse_args()

    ours = _read_summaries(args.work / "eval")
    base = _read_summaries(args.work / "eval_baseline")
    metrics: dict[str, Any] = dict(ours)
    if base:
        metrics["baseline"] = {"model": str(args.baseline), **base}
    attempts = ours.get("unseen" + ATTEMPTS_SUFFIX, {}).get("attempts")
    metrics["targets"] = _targets(ours, base)
    if attempts is not None:
        metrics["targets"].update({f"{name} [{attempts} attempts]": value for name, value
                                   in _targets(ours, base, ATTEMPTS_SUFFIX).items()})
    datasets: list[dict[str, Any]] = []
    for data_dir in args.data:
        if not (data_dir / "manifest.json").is_file():
            continue
        manifest = json.loads((data_dir / "manifest.json").read_text(encoding="utf-8"))
        datasets.append({"path": str(data_dir), "teacher": manifest.get("teacher"),
                         "maps": manifest.get("maps_total"), **manifest.get("counts", {}),
                         "pair_sampling": manifest.get("config", {}).get("pair_sampling")})
    if datasets:
        metrics["datasets"] = datasets
    cae_last = _last_row(args.work / "cae" / "learning_curve.csv")
    lstm_last = _last_row((args.lstm_run or args.work / "lstm") / "learning_curve.csv")
    metrics["training"] = {"cae_last_epoch": cae_last, "lstm_last_epoch": lstm_last}
    args.model.mkdir(parents=True, exist_ok=True)
    (args.model / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n",
                                             encoding="utf-8")

    from lstm_planner_core.models import general_beats_paper
    promoted, reason = general_beats_paper(args.model)
    labels = (("unseen, paper generator, Cs -> Cg", "unseen"),
              ("unseen, varied generator, Cs -> Cg", "unseen_varied"),
              ("unseen, varied generator, anywhere", "unseen_varied_anywhere"),
              ("the paper's 10 maps (Table 3)", "table3_paper_maps"))
    if attempts is not None:
        labels += tuple((f"{label}, {attempts} attempts", key + ATTEMPTS_SUFFIX)
                        for label, key in labels)
    rows = "\n".join(_spread_row(label, ours.get(key, {}), base.get(key, {}))
                     for label, key in labels)
    targets = "\n".join(
        f"| {name} | {'n/a' if t['value'] is None else round(t['value'], 4)} | "
        f"{'not measured' if t['met'] is None else ('met' if t['met'] else 'NOT met')} |"
        for name, t in metrics["targets"].items())
    text = string.Template(TEMPLATE.read_text(encoding="utf-8")).safe_substitute(
        command=args.command, recipe=args.recipe,
        dataset="; ".join(json.dumps(d) for d in datasets) if datasets else "not recorded",
        spread_rows=rows, targets=targets, perturb=_perturb_rows(ours.get("perturb", {})),
        perturb_attempts=_perturb_rows(ours.get("perturb" + ATTEMPTS_SUFFIX, {})),
        attempts=attempts if attempts is not None else "several",
        promoted="yes" if promoted else "no", promotion_reason=reason,
        baseline=args.baseline, cae_last=json.dumps(cae_last), lstm_last=json.dumps(lstm_last))
    (args.model / "MODEL_CARD.md").write_text(text, encoding="utf-8")
    print(f"wrote {args.model / 'metrics.json'} and {args.model / 'MODEL_CARD.md'}; preferred "
          f"over paper: {'general' if promoted else 'paper'} ({reason})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
