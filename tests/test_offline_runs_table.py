"""scripts/offline_runs_table.py: docs/results.md's per-run CQL table is what the archived runs say."""

import importlib.util
import subprocess
import sys

from .conftest import ROOT

spec = importlib.util.spec_from_file_location("offline_runs_table", ROOT / "scripts" / "offline_runs_table.py")
offline_runs_table = importlib.util.module_from_spec(spec)
spec.loader.exec_module(offline_runs_table)


def test_the_docs_cql_table_is_the_archived_runs():
    table = offline_runs_table.table(ROOT / "results" / "fast-offline", "cql", ["iql", "td3bc"],
                                     ["cql_term", "q_data_mean", "alpha"])
    lines = table.splitlines()
    assert len(lines) == 2 + 24  # every env x split x replicate of the fast grid
    assert table in (ROOT / "docs" / "results.md").read_text()


def test_fmt_keeps_three_digits_and_whole_hundreds():
    assert [offline_runs_table.fmt(x) for x in (1000.0, 114.63, 23.04, -0.1146, 0.6612)] == [
        "1000", "115", "23", "-0.115", "0.661"]


def test_a_root_without_runs_or_a_missing_column_is_one_line_and_exit_2(tmp_path):
    script = str(ROOT / "scripts" / "offline_runs_table.py")
    proc = subprocess.run([sys.executable, script, str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == "" and proc.stderr.count("\n") == 1
    assert "no cql runs" in proc.stderr and "archive_runs.py" in proc.stderr
    proc = subprocess.run([sys.executable, script, str(ROOT / "results" / "fast-offline"), "--stats", "nope"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "no column nope" in proc.stderr
