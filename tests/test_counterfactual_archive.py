"""The archived counterfactual benchmark on the fast-v2 preset's boxed worlds (results/counterfactuals-v2)."""

import csv

from .conftest import ROOT

ARCHIVE = ROOT / "results" / "counterfactuals-v2"
BASELINES = ("MLP delta (interventional)", "MLP next (interventional)", "MOPO (interventional)")


def goal_ratios() -> dict[str, tuple[float, str]]:
    """Per env: MOOD-CRL's counterfactual s' MAE in support over the best interventional baseline's, and which."""
    rows = list(csv.DictReader((ARCHIVE / "counterfactuals.csv").read_text().splitlines()))
    ratios = {}
    for env in dict.fromkeys(r["env"] for r in rows):
        mae = {r["answer"]: float(r["s_mae_in"]) for r in rows if r["env"] == env}
        best = min(BASELINES, key=mae.__getitem__)
        ratios[env] = (mae["MOOD-CRL (counterfactual)"] / mae[best], best.removesuffix(" (interventional)"))
    return ratios


def test_the_box_changes_no_counterfactual_answer():
    """The benchmark on the same worlds with and without the support box: byte-identical tables."""
    boxed, unboxed = ARCHIVE / "counterfactuals.csv", ARCHIVE / "counterfactuals-unboxed.csv"
    assert boxed.read_bytes() == unboxed.read_bytes()
    assert len(goal_ratios()) == 4


def test_the_docs_rerun_ratios_are_the_archived_run():
    """docs/counterfactuals.md's rerun table: each env's goal ratio and best baseline, from the archived CSV."""
    doc = (ROOT / "docs" / "counterfactuals.md").read_text().split("**Rerun on the fast-v2 worlds.**")[1]
    for env, (ratio, best) in goal_ratios().items():
        row = next(line for line in doc.splitlines() if line.startswith(f"| {env} |"))
        assert row.split(" | ")[1:3] == [f"{ratio:.2f}", best], row
        assert ratio > 0.5  # the goal (<= 0.5) is missed on every env rerun, as the docs say
