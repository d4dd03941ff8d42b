"""workflow/Snakefile: the paper's grid as jobs (a dry run counts them), independent replicates (each its own
data set, models and policies, under its own folder), the worlds and their accuracy as targets of their own, a
tiny grid run to its report through Snakemake's generic cluster executor with every job a separate background
process (tests/cluster/), reruns that skip what is finished, and a killed training job that continues from its
run folder."""

import csv
import importlib.util
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from .conftest import ROOT

pytest.importorskip("snakemake")
pytest.importorskip("snakemake_executor_plugin_cluster_generic")

SNAKEFILE = ROOT / "workflow" / "Snakefile"
CLUSTER = ROOT / "tests" / "cluster"
# One env, one setting, one replicate, and a rule of each kind: a flow world, an MLP world, Online, OptiDICE.
TINY = ["preset=tiny", "envs=[InvertedPendulum]", "settings=[reinforce-low]",
        "methods=[Online,MOOD-CRL,MLP,OptiDICE]", "replicates=[0]"]


def snakemake(*args: str, cwd: Path, config: list[str], **kw) -> subprocess.CompletedProcess:
    """snakemake on workflow/Snakefile from ``cwd`` (targets go in ``args``: --config takes every word after
    it); jobs run mood with one torch thread."""
    return subprocess.run([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), *args, "--config", *config],
                          cwd=cwd, capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"}, **kw)


def job_stats(out: str) -> dict[str, int]:
    """Snakemake's 'Job stats' table (rule -> jobs)."""
    table = out.split("Job stats:", 1)[1].split("\n\n", 1)[0]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.M) if m[1] != "total"}


def shell_commands(out: str) -> list[str]:
    """The mood commands of a dry run's output."""
    return [line.removeprefix("Shell command: ") for line in out.splitlines() if "--threads 1" in line]


def test_dry_run_of_the_paper_grid_over_four_envs_counts_the_jobs_per_rule(tmp_path):
    out = snakemake("-n", cwd=tmp_path, config=["preset=paper"])
    assert out.returncode == 0, out.stdout + out.stderr
    # per env and replicate (3): 1 collect, 2 splits, 4 flows (crl, rl x low, medium), 8 worlds (4 kinds x 2),
    # 12 runs in worlds (3 settings x 4 methods), 2 Online (reinforce, ppo), 2 OptiDICE, 6 IQL, TD3+BC and CQL
    assert job_stats(out.stdout) == {"collect": 12, "split": 24, "fit_flow": 48, "fit_mapper": 96, "train_policy": 144,
                                     "train_online": 24, "train_optidice": 24, "train_offline": 72, "report": 1,
                                     "all": 1}
    cmds = shell_commands(out.stdout)
    assert len(cmds) == 445
    assert sorted(c.split(" --seed ")[1].split()[0] for c in cmds if "collect --env HalfCheetah-v5 --episodes 3000 "
                  in c) == ["0", "1", "2"]
    training = [c for c in cmds if re.search(r" (fit-flow|fit-mapper|train-policy) ", c)]
    assert len(training) == 408 and all(" --resume " in c for c in training)
    assert sum("--epochs 2000" in c for c in training) == 48 and sum("--epochs 1000" in c for c in training) == 96
    assert sum("--algo reinforce --episodes 5000" in c for c in training) == 60
    assert sum("--algo optidice --data runs/paper/Hopper/r1/medium.h5 --episodes 3000 --alpha 0.1 --seed 1 " in c
               for c in training) == 1
    # IQL, TD3+BC and CQL: one run per env x data split x replicate, budgeted in gradient steps
    assert sum("--algo iql --data runs/paper/Hopper/r1/low.h5 --steps 1000000 --seed 1 --setting iql-low "
               "--eval-every 5000 --eval-episodes 20" in c for c in training) == 1
    assert sum(f"--algo {a} --data " in c for c in training for a in ("iql", "td3bc", "cql")) == 72
    # the preset's method options and evaluations reach every command they apply to
    policies = [c for c in training if " train-policy " in c and " --steps " not in c]
    assert all("--eval-every 100 --eval-episodes 20" in c for c in policies)
    assert sum("--ood-cut terminal --ood-score tuple" in c for c in policies) == 72  # MOOD-CRL and MOOD-RL
    assert sum("--logp-quantile 0.01" in c for c in training) == 48  # the flow worlds
    assert sum("--target delta" in c for c in training) == 72  # the flows and the MLP worlds
    assert sum("--step eager" in c for c in policies) == 144  # the frozen preset's world step, as it ran
    assert sum("--state-box off" in c for c in training) == 48  # the flow worlds: the paper's, no box
    assert [c.split(" 1 ", 1)[1] for c in cmds if " report " in c] == ["report --grid runs/paper -o runs/paper/report"]


def test_each_replicate_has_its_own_data_models_and_policy_seed(tmp_path):
    out = snakemake("-n", cwd=tmp_path, config=[*TINY[:-1], "replicates=[0,1]"])
    assert out.returncode == 0, out.stdout + out.stderr
    cmds = shell_commands(out.stdout)
    collects = sorted(c for c in cmds if " collect " in c)
    assert [c.split("--episodes 150 ", 1)[1] for c in collects] == [
        "--seed 0 -q -o runs/tiny/InvertedPendulum/r0/data.h5", "--seed 1 -q -o runs/tiny/InvertedPendulum/r1/data.h5"]
    # every stage of replicate R reads and writes only R's folder, with --seed R
    for c in cmds:
        if " report " in c:
            continue
        folders = set(re.findall(r"runs/tiny/InvertedPendulum/r(\d)/", c))
        assert len(folders) == 1 and f"--seed {folders.pop()} " in c, c
    outputs = [c.rsplit(" -o ", 1)[1] for c in cmds if " -o " in c]
    assert len(outputs) == len(set(outputs)) == 21  # 10 per replicate (the cluster test's 11 but the report) + report
    assert "runs/tiny/InvertedPendulum/r1/reinforce-low/MOOD-CRL/seed1.pt" in outputs
    assert "runs/tiny/InvertedPendulum/r1/online-reinforce/seed1.pt" in outputs
    refused = snakemake("-n", cwd=tmp_path, config=[*TINY[:-1], "seeds=[0]"])
    assert refused.returncode != 0 and "config seeds: replaced by replicates" in refused.stdout + refused.stderr


def test_the_worlds_and_their_accuracy_are_targets_without_policy_runs(tmp_path):
    out = snakemake("-n", "eval_model", cwd=tmp_path, config=["preset=fast", "envs=[InvertedPendulum,Walker2d]",
                                                                "replicates=[0,1]"])
    assert out.returncode == 0, out.stdout + out.stderr
    # low -> medium on both envs, medium -> low on InvertedPendulum only (config eval_model_medium), per replicate;
    # the five world kinds on each of those splits; the scoring sets are the subsampled splits' episodes whole
    assert job_stats(out.stdout) == {"collect": 4, "split": 8, "episodes_split": 8, "fit_flow": 12, "fit_mapper": 30,
                                     "model_accuracy": 6, "eval_model": 1}
    evals = [c for c in shell_commands(out.stdout) if " eval-model " in c]
    r1 = "runs/fast/InvertedPendulum/r1"
    assert (f"eval-model MOOD-CRL={r1}/models/world-crl-medium.pt MOOD-RL={r1}/models/world-rl-medium.pt "
            f"MLP={r1}/models/world-mlp-medium.pt MLP-next={r1}/models/world-mlp-next-medium.pt "
            f"MOPO={r1}/models/world-mopo-medium.pt --data {r1}/medium-episodes.h5 --other {r1}/low-episodes.h5 "
            f"--horizons 1,5,10,25,50 --starts 500 --seed 1 --step eager --device cpu --json {r1}/eval-medium.json "
            f"-o {r1}/eval-medium") in [c.split(" 1 ", 1)[1] for c in evals]
    fits = [c for c in shell_commands(out.stdout) if " fit-mapper " in c]
    assert sum("--kind mlp --target next" in c for c in fits) == 6 and not any("train-policy" in c
                                                                               for c in out.stdout.splitlines())
    worlds = snakemake("-n", "worlds", cwd=tmp_path, config=TINY)
    assert worlds.returncode == 0 and "train_policy" not in worlds.stdout and "fit_mapper" in worlds.stdout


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

    grid = tmp_path / "runs" / "tiny" / "InvertedPendulum" / "r0"
    for stage in ["data", "models/flow-crl-low", "models/world-crl-low", "models/world-mlp-low",
                  "reinforce-low/MOOD-CRL/seed0", "reinforce-low/MLP/seed0", "online-reinforce/seed0",
                  "optidice-low/seed0"]:
        assert (grid / stage / "result.json").is_file(), stage
    with open(tmp_path / "runs" / "tiny" / "report" / "runs.csv", newline="") as f:
        runs = list(csv.DictReader(f))
    assert sorted(row["method"] for row in runs) == ["MLP", "MOOD-CRL", "Online", "OptiDICE"]
    assert {row["replicate"] for row in runs} == {"0"} and all(row["last_return"] for row in runs)
    assert "over replicates" in (tmp_path / "runs" / "tiny" / "report" / "results.md").read_text()
    # the preset's method options are in the run folders' saved configs
    policy = yaml.safe_load((grid / "reinforce-low" / "MOOD-CRL" / "seed0" / "config.yaml").read_text())
    assert (policy["ood_cut"], policy["ood_score"], policy["eval_every"], policy["eval_episodes"]) == (
        "terminal", "tuple", 100, 20)
    world = yaml.safe_load((grid / "models" / "world-crl-low" / "config.yaml").read_text())
    flow = yaml.safe_load((grid / "models" / "flow-crl-low" / "config.yaml").read_text())
    assert (world["logp_quantile"], world["seed"], flow["target"]) == (0.01, 0, "delta")
    assert (tmp_path / "runs" / "tiny" / "report" / "figure.png").stat().st_size > 0

    again = snakemake("-n", cwd=tmp_path, config=TINY)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr


@pytest.mark.slow
def test_the_eval_model_target_fits_the_five_worlds_and_scores_them(tmp_path):
    config = ["preset=tiny", "envs=[InvertedPendulum]", "replicates=[1]", "eval_model_medium=[]"]
    run = snakemake("--cores", "2", "eval_model", cwd=tmp_path, config=config, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    rep = tmp_path / "runs" / "tiny" / "InvertedPendulum" / "r1"
    with open(rep / "eval-low" / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["world"] for r in rows} == {"MOOD-CRL", "MOOD-RL", "MLP", "MLP-next", "MOPO"}
    assert {r["split"] for r in rows} == {"train", "other"} and (rep / "eval-low.json").is_file()
    assert not list(rep.glob("*/*/seed*.pt")) and not (rep / "eval-medium").exists()  # no policy, one direction
    assert yaml.safe_load((rep / "data" / "config.yaml").read_text())["seed"] == 1  # replicate 1's own data
    # scripts/model_accuracy.py tables the workflow's replicates as data seeds
    spec = importlib.util.spec_from_file_location("model_accuracy", ROOT / "scripts" / "model_accuracy.py")
    accuracy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(accuracy)
    table = accuracy.collect_rows(tmp_path / "runs" / "tiny", "other")
    assert [seed for seed, _ in table[("InvertedPendulum", "low -> medium", "MOOD-CRL", 5)]] == [1]
    medians = accuracy.collect_rows(tmp_path / "runs" / "tiny", "other", "s_median")
    want = [float(r["s_median"]) for r in rows if (r["world"], r["split"], r["measure"], r["horizon"])
            == ("MOOD-CRL", "other", "open_loop", "5")]
    assert [v for _, v in medians[("InvertedPendulum", "low -> medium", "MOOD-CRL", 5)]] == want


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
    target = str(tmp_path / "grid" / "InvertedPendulum" / "r0" / "models" / "flow-crl-low.pt")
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


def test_the_new_preset_version_records_the_default_world_step(tmp_path):
    """fast-v2 is fast with ``--step auto`` in every world's policy run and the flow worlds' support box of
    margin 0.1; fast keeps the eager step and no box."""
    for preset, step in (("fast-v2", "auto"), ("fast", "eager")):
        out = snakemake("-n", cwd=tmp_path, config=[f"preset={preset}", "envs=[Hopper]", "replicates=[0]",
                                                    "settings=[ppo-low]"])
        assert out.returncode == 0, out.stdout + out.stderr
        worlds = [c for c in shell_commands(out.stdout) if " train-policy --world " in c]
        assert len(worlds) == 4 and all(f" --step {step} " in c for c in worlds), worlds
        flows = [c for c in shell_commands(out.stdout) if " fit-mapper " in c and " --flow " in c]
        box = "0.1" if preset == "fast-v2" else "off"
        assert len(flows) == 2 and all(f" --state-box {box} " in c for c in flows), flows
