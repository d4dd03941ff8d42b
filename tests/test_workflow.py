"""workflow/Snakefile: the paper's grid as jobs (a dry run counts them), a tiny grid run to its report through
Snakemake's generic cluster executor with every job a separate background process (tests/cluster/), reruns
that skip what is finished, and a killed training job that continues from its run folder."""

import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import ROOT

pytest.importorskip("snakemake")
pytest.importorskip("snakemake_executor_plugin_cluster_generic")

SNAKEFILE = ROOT / "workflow" / "Snakefile"
CLUSTER = ROOT / "tests" / "cluster"
# One env, one setting, one seed, and a rule of each kind: a flow world, an MLP world, Online, OptiDICE.
TINY = ["preset=tiny", "envs=[InvertedPendulum]", "settings=[reinforce-low]",
        "methods=[Online,MOOD-CRL,MLP,OptiDICE]", "seeds=[0]"]


def snakemake(*args: str, cwd: Path, config: list[str], **kw) -> subprocess.CompletedProcess:
    """snakemake on workflow/Snakefile from ``cwd`` (targets go in ``args``: --config takes every word after
    it); jobs run mood with one torch thread."""
    return subprocess.run([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), *args, "--config", *config],
                          cwd=cwd, capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"}, **kw)


def job_stats(out: str) -> dict[str, int]:
    """Snakemake's 'Job stats' table (rule -> jobs)."""
    table = out.split("Job stats:", 1)[1].split("\n\n", 1)[0]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.M) if m[1] != "total"}


def test_dry_run_of_the_paper_grid_over_four_envs_counts_the_jobs_per_rule(tmp_path):
    out = snakemake("-n", cwd=tmp_path, config=["preset=paper"])
    assert out.returncode == 0, out.stdout + out.stderr
    # per env: 1 collect, 2 splits, 4 flows (crl, rl x low, medium), 8 worlds (4 kinds x 2);
    # per env and seed: 12 runs in worlds (3 settings x 4 methods), 2 Online (reinforce, ppo), 2 OptiDICE
    assert job_stats(out.stdout) == {"collect": 4, "split": 8, "fit_flow": 16, "fit_mapper": 32, "train_policy": 144,
                                     "train_online": 24, "train_optidice": 24, "report": 1, "all": 1}
    cmds = [line.removeprefix("Shell command: ") for line in out.stdout.splitlines() if "--threads 1" in line]
    assert len(cmds) == 253
    assert sum("collect --env HalfCheetah-v5 --episodes 3000 --seed 0" in c for c in cmds) == 1
    training = [c for c in cmds if re.search(r" (fit-flow|fit-mapper|train-policy) ", c)]
    assert len(training) == 240 and all(" --resume " in c for c in training)
    assert sum("--epochs 2000" in c for c in training) == 16 and sum("--epochs 1000" in c for c in training) == 32
    assert sum("--algo reinforce --episodes 5000" in c for c in training) == 60
    assert sum("--algo optidice --data runs/paper/Hopper/medium.h5 --episodes 3000" in c for c in training) == 3
    assert [c.split(" 1 ", 1)[1] for c in cmds if " report " in c] == ["report --grid runs/paper -o runs/paper/report"]


def test_the_slurm_profile_submits_with_the_account_and_partition_given(tmp_path):
    out = snakemake("-n", "--profile", str(ROOT / "workflow" / "profiles" / "slurm"), "--default-resources",
                    "slurm_account=acct", "slurm_partition=part", cwd=tmp_path, config=TINY)
    assert out.returncode == 0, out.stdout + out.stderr
    fit = out.stdout.split("rule fit_flow:", 1)[1].split("Shell command:", 1)[0]
    assert "slurm_account=acct" in fit and "slurm_partition=part" in fit
    assert "runtime=2880" in fit and "mem_mb=8000" in fit  # workflow/config.yaml's resources
    cuda = snakemake("-n", "-p", cwd=tmp_path, config=[*TINY, "device=cuda"])
    fit = cuda.stdout.split("rule fit_flow:", 1)[1].split("\n\n", 1)[0]
    assert "gpu=1" in fit and "--device cuda" in fit


@pytest.mark.slow
def test_a_tiny_grid_runs_to_its_report_through_the_cluster_executor_and_a_rerun_does_nothing(tmp_path):
    jobs = tmp_path / "cluster"
    cluster = ["--executor", "cluster-generic", "--jobs", "2", "--seconds-between-status-checks", "1",
               "--cluster-generic-submit-cmd", f"bash {CLUSTER / 'submit.sh'}",
               "--cluster-generic-status-cmd", f"bash {CLUSTER / 'status.sh'}",
               "--cluster-generic-cancel-cmd", str(CLUSTER / "cancel.sh")]
    env = {**os.environ, "LOCAL_CLUSTER_DIR": str(jobs)}
    run = subprocess.run([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), *cluster, "--config", *TINY],
                         cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    # every job but the local `all` went through submit.sh as its own process, polled by status.sh to success
    submitted = re.findall(r"Submitted job \d+ with external jobid '(job\.\w+)'", run.stdout + run.stderr)
    assert len(submitted) == 11 and sorted(submitted) == sorted(p.name for p in jobs.iterdir())
    assert all((jobs / j / "exit").read_text().strip() == "0" for j in submitted)
    assert len({(jobs / j / "pid").read_text() for j in submitted}) == 11

    grid = tmp_path / "runs" / "tiny" / "InvertedPendulum"
    for stage in ["data", "models/flow-crl-low", "models/world-crl-low", "models/world-mlp-low",
                  "reinforce-low/MOOD-CRL/seed0", "reinforce-low/MLP/seed0", "online-reinforce/seed0",
                  "optidice-low/seed0"]:
        assert (grid / stage / "result.json").is_file(), stage
    with open(tmp_path / "runs" / "tiny" / "report" / "runs.csv", newline="") as f:
        methods = sorted(row["method"] for row in csv.DictReader(f))
    assert methods == ["MLP", "MOOD-CRL", "Online", "OptiDICE"]
    assert (tmp_path / "runs" / "tiny" / "report" / "figure.png").stat().st_size > 0

    again = snakemake("-n", cwd=tmp_path, config=TINY)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr


def fit_flow_processes(marker: str) -> list[int]:
    """Pids of running fit-flow stages whose command line contains ``marker``."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"fit-flow" in cmd and any(marker.encode() in c for c in cmd):
            pids.append(int(proc.name))
    return pids


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the running stage in /proc")
def test_a_killed_training_job_keeps_its_run_folder_and_the_next_run_resumes_it(tmp_path):
    config = [*TINY, f"root={tmp_path / 'grid'}", "flow_epochs=400"]
    target = str(tmp_path / "grid" / "InvertedPendulum" / "models" / "flow-crl-low.pt")
    run_dir = Path(target.removesuffix(".pt"))
    first = subprocess.Popen([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), "--cores", "1", target,
                              "--config", *config], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    t0 = time.time()
    while not (run_dir / "resume.pt").exists():  # the fit's first checkpoint (every 50 epochs)
        assert first.poll() is None and time.time() - t0 < 120, "no checkpoint appeared"
        time.sleep(0.05)
    for pid in fit_flow_processes(str(tmp_path)):
        os.kill(pid, signal.SIGKILL)  # the stage dies as on a lost node or at a time limit
    log, _ = first.communicate(timeout=60)
    assert first.returncode != 0 and "Error in rule fit_flow" in log, log
    assert not Path(target).exists() and (run_dir / "resume.pt").is_file()
    with open(run_dir / "metrics.csv", newline="") as f:
        before = list(csv.DictReader(f))

    second = snakemake("--cores", "1", target, cwd=tmp_path, config=config)
    assert second.returncode == 0, second.stdout + second.stderr
    log = second.stdout + second.stderr
    assert "fit-flow" in log and "--resume" in log
    with open(run_dir / "metrics.csv", newline="") as f:
        after = list(csv.DictReader(f))
    # the rows up to the checkpoint are the killed run's own (their wall times too): it continued, not restarted
    assert len(after) == 400 and len(before) >= 50 and after[:50] == before[:50]
    assert Path(target).is_file() and not (run_dir / "resume.pt").exists()
