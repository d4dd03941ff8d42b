"""scripts/grid_goals.py: the per-cell goal check read from `mood report --grid`'s results.csv."""

import csv
import importlib.util
import re
from pathlib import Path

from .conftest import ROOT

spec = importlib.util.spec_from_file_location("grid_goals", ROOT / "scripts" / "grid_goals.py")
grid_goals = importlib.util.module_from_spec(spec)
spec.loader.exec_module(grid_goals)

CSV = """env,setting,method,return,se,seeds,episodes,paper
Hopper,ppo-low,Online,300,5,3,1500,565
Hopper,ppo-low,MOOD-CRL,280,9,3,1500,280
Hopper,ppo-low,MOPO,290,1,3,1500,215
Hopper,ppo-low,MLP,100,50,3,1500,55
Hopper,ppo-low,OptiDICE,280,2,3,600,120
Hopper,ppo-low,IQL,250,20,3,2500,
Hopper,ppo-low,TD3+BC,310,10,3,2500,
Hopper,ppo-medium,MOOD-CRL,300,2,3,1500,400
"""


def test_goals_compare_means_and_leave_missing_methods_unassessed(tmp_path, capsys):
    path = tmp_path / "results.csv"
    path.write_text(CSV)
    rows = grid_goals.goals(str(path))
    assert rows == [  # a tie is not "above"; a method without runs in the cell is not assessed (None)
        ("Hopper", "ppo-low", {"paper": True, "0.9x Online": True, "> MOPO": False, "> MLP": True,
                               "> OptiDICE": False, "> MOOD-RL": None, "> IQL": True, "> TD3+BC": False,
                               "> CQL": None}),
        ("Hopper", "ppo-medium", {"paper": False, "0.9x Online": None, "> MOPO": None, "> MLP": None,
                                  "> OptiDICE": None, "> MOOD-RL": None, "> IQL": None, "> TD3+BC": None,
                                  "> CQL": None})]
    grid_goals.main(str(path))
    out = capsys.readouterr().out
    assert "| Hopper | ppo-low | yes | yes | no | yes | no | - | yes | no | - | 4 / 7 |" in out
    assert "| Hopper | ppo-medium | no | - | - | - | - | - | - | - | - | 0 / 1 |" in out
    assert "paper 1/2, 0.9x Online 1/1" in out and "TD3+BC 0/1" in out and "CQL" not in out.splitlines()[-1]


def test_a_missing_or_foreign_csv_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys

    foreign = tmp_path / "other.csv"
    foreign.write_text("a,b\n1,2\n")
    for path, says in ((tmp_path / "none.csv", "cannot read"), (foreign, "has no column env, method, paper")):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "grid_goals.py"), str(path)],
                              capture_output=True, text=True)
        assert proc.returncode == 2 and proc.stdout == ""
        assert proc.stderr.count("\n") == 1 and says in proc.stderr and "mood report --grid" in proc.stderr


def test_the_readme_counts_against_the_offline_agents_are_the_archived_reports():
    """README.md's comparison with IQL, TD3+BC and CQL is what the archived report (results/fast-offline) says."""
    report = ROOT / "results" / "fast-offline" / "report" / "results.csv"
    rows = grid_goals.goals(str(report))
    assert len(rows) == 12
    assert sum(met["> IQL"] is True for _, _, met in rows) == 3
    assert sum(met["> TD3+BC"] is True for _, _, met in rows) == 6
    with open(report, newline="") as f:
        table = list(csv.DictReader(f))
    cells = {(r["env"], r["setting"], r["method"]): float(r["return"]) for r in table}
    cql_replicates = {r["env"]: int(r["replicates"]) for r in table if r["method"] == "CQL"}
    assert cql_replicates == {"InvertedPendulum": 3, "Hopper": 3, "Walker2d": 3, "HalfCheetah": 3}
    assert len([k for k in cells if k[2] == "CQL"]) == 12 and sum(met["> CQL"] is True for _, _, met in rows) == 7
    boxed = grid_goals.goals(str(report.parent.parent / "report-v2" / "results.csv"))
    assert sum(met["> CQL"] is True for _, _, met in boxed) == 7
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert re.search(r"above IQL in 3 of the 12 cells and above TD3\+BC in 6", readme)
    assert re.search(r"CQL at 5,000 steps is below MOOD-CRL in 7 of 12", readme)


def test_the_results_summary_counts_against_the_offline_agents_are_the_archived_reports():
    """docs/results.md's summary table: cells meeting "> IQL", "> TD3+BC" and "> CQL" per row, from the reports."""
    archive = ROOT / "results" / "fast-offline"
    fast = grid_goals.goals(str(archive / "report" / "results.csv"))
    rerun = grid_goals.goals(str(archive / "report-v2" / "results.csv"))
    boxed = [r for r in rerun if r[1].endswith("-low")]
    medium = [r for r in rerun if r[1] == "ppo-medium"]
    goals = ("> IQL", "> TD3+BC", "> CQL")

    def counts(rows):
        return " | ".join(str(sum(met[g] is True for _, _, met in rows)) for g in goals)

    summary = (ROOT / "docs" / "results.md").read_text().split("## Setup")[0]
    for label, rows in (("| InvertedPendulum, reinforce-low, ppo-low and ppo-medium | fast |",
                         [r for r in fast if r[0] == "InvertedPendulum"]),
                        ("| Hopper, Walker2d and HalfCheetah (3 cells each) | fast |",
                         [r for r in fast if r[0] != "InvertedPendulum"]),
                        ("| the eight low-data cells of the four envs with the support box |", boxed),
                        ("| the four envs' ppo-medium cells with the support box |", medium)):
        row = next(line for line in summary.splitlines() if line.startswith(label))
        assert row.split(" | ")[-4:-1] == counts(rows).split(" | "), (label, counts(rows))


def test_the_readme_goal_counts_are_the_archived_grids(tmp_path):
    """README.md's goal counts: the fast grid's (results/fast, reported here) and the support box's (fast-v2)."""
    from mood_cli.stages.report import run_grid_report

    def met(rows, keep):
        kept = [v for env, setting, m in rows if keep(env, setting) for v in m.values() if v is not None]
        return sum(kept), len(kept)

    fast_csv = run_grid_report(str(ROOT / "results" / "fast"), str(tmp_path)).csv_path
    boxed_csv = ROOT / "results" / "fast-v2" / "report" / "results.csv"
    fast, boxed = grid_goals.goals(str(fast_csv)), grid_goals.goals(str(boxed_csv))
    assert met(fast, lambda env, _: env == "InvertedPendulum") == (14, 18)
    assert met(fast, lambda env, _: env != "InvertedPendulum") == (25, 54)
    per_goal = {g: [m[g] for env, _, m in fast if env != "InvertedPendulum"] for g in ("paper", "0.9x Online")}
    assert per_goal["paper"].count(True) == 4 and per_goal["0.9x Online"].count(True) == 2
    ip = {(s, g): m[g] for env, s, m in fast if env == "InvertedPendulum" for g in m}
    assert all(ip[(s, g)] for s in ("reinforce-low", "ppo-low", "ppo-medium")
               for g in ("> MOPO", "> MLP", "> MOOD-RL", "0.9x Online"))
    assert [s for s in ("reinforce-low", "ppo-low", "ppo-medium") if not ip[(s, "paper")]] == [
        "reinforce-low", "ppo-medium"]
    assert not ip[("reinforce-low", "> OptiDICE")] and not ip[("ppo-low", "> OptiDICE")]
    low = lambda _, setting: setting.endswith("-low")  # noqa: E731
    assert met(fast, low) == (21, 48) and met(boxed, low) == (26, 48)
    medium = lambda _, setting: setting == "ppo-medium"  # noqa: E731
    assert met(fast, medium) == (18, 24) and met(boxed, medium) == (15, 24)
    assert met(fast, lambda *_: True) == (39, 72) and met(boxed, lambda *_: True) == (41, 72)

    def mood_crl(report_csv):
        return next(round(float(r["return"])) for r in csv.DictReader(Path(report_csv).read_text().splitlines())
                    if (r["env"], r["setting"], r["method"]) == ("HalfCheetah", "ppo-medium", "MOOD-CRL"))

    assert (mood_crl(fast_csv), mood_crl(boxed_csv)) == (1299, 326)
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "InvertedPendulum: MOOD-CRL meets 14 of 18 goals, above MOPO, the MLP and MOOD-RL and at least 0.9x " \
        "Online in every cell, below the paper on 2 cells and OptiDICE on both low-data ones" in readme
    assert "HalfCheetah: 25 of 54, above the paper on 4 of 9 cells, 0.9x Online on 2" in readme
    assert "the twelve cells meet 41 goals of 72 (39 before): 26 of 48 in the low-data cells (21 before) and 15 " \
        "of 24 on the medium split (18), where HalfCheetah's MOOD-CRL falls from 1299 to 326" in readme
    results = " ".join((ROOT / "docs" / "results.md").read_text().split())
    assert "MOOD-CRL meets 41 of the 72 goals against 39" in results


def test_the_readme_diverged_count_is_the_archived_box_sweep():
    """README.md: with the support box, 23 of the 24 flow worlds have no diverged 25-step open-loop rollout."""
    import json

    sweeps = sorted((ROOT / "results" / "state-box").glob("*/r*/box-sweep/m0.1/eval-low.json"))
    clean = []
    for path in sweeps:
        rows = json.loads(path.read_text())["rows"]
        for world in ("MOOD-CRL", "MOOD-RL"):
            (diverged,) = [r["diverged"] for r in rows if r["world"] == world and r["split"] == "other"
                           and r["measure"] == "open_loop" and r["horizon"] == 25]
            clean.append(diverged == 0)
    assert (sum(clean), len(clean)) == (23, 24)
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "no diverged 25-step open-loop rollout in 23 of 24 worlds" in readme


def test_the_docs_grid_figures_are_the_archived_reports():
    """docs/figures' grid figures are the archived reports' own figure.png, not an older render."""
    figures, results = ROOT / "docs" / "figures", ROOT / "results"
    assert (figures / "fast_v2_support_box_grid.png").read_bytes() == (
        results / "fast-v2" / "report" / "figure.png").read_bytes()
    assert (figures / "fast_grid_offline_baselines.png").read_bytes() == (
        results / "fast-offline" / "report" / "figure.png").read_bytes()
