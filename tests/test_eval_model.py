"""`mood eval-model`: one-step and open-loop H-step errors from consecutive steps of the data's episodes."""

import csv
import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mood_cli.cli.app import app
from mood_cli.core.artifacts import load_checkpoint
from mood_cli.data.datasets import load_dataset
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.stages.collect import CollectConfig, run_collect
from mood_cli.stages.eval_model import consecutive_run, open_loop_errors
from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper
from mood_cli.stages.split import SplitConfig, run_split

from .test_hostile import check

runner = CliRunner()


@pytest.fixture(scope="module")
def setup(ip_data, ip_world, tmp_path_factory):
    d = tmp_path_factory.mktemp("eval_model")
    low, other = d / "low.h5", d / "other.h5"
    run_split(SplitConfig(str(ip_data), str(low), episodes="0:80"))
    run_split(SplitConfig(str(ip_data), str(other), episodes="80:120"))
    mlp = d / "mlp.pt"
    run_fit_mapper(FitMapperConfig(str(ip_data), str(mlp), kind="mlp", epochs=1, hidden=(16,), quiet=True))
    return {"low": low, "other": other, "crl": ip_world, "mlp": mlp, "dir": d}


def test_consecutive_run_counts_steps_of_one_episode(setup):
    data = load_dataset(setup["low"])
    run = consecutive_run(data)
    ep, st = data.episode_index, data.step_index
    for i in np.random.default_rng(0).choice(len(run), 50, replace=False):
        k = run[i]
        assert (ep[i:i + k] == ep[i]).all() and (np.diff(st[i:i + k]) == 1).all()
        j = i + k  # the run is maximal: row j is not the next step of row j - 1's episode
        assert j == len(run) or ep[j] != ep[j - 1] or st[j] != st[j - 1] + 1
    # a subsample of rows breaks the runs: a removed row ends them
    sub = data.select(np.arange(0, len(data), 2))
    assert consecutive_run(sub).max() == 1


def test_open_loop_error_replays_the_data_s_actions_from_its_state(setup):
    data = load_dataset(setup["other"])
    world = world_from_checkpoint(load_checkpoint(setup["mlp"], "world")).eval()
    e = open_loop_errors(world, data, 3, 20, 0, torch.device("cpu"))
    run = consecutive_run(data)
    pick = np.sort(np.random.default_rng(0).choice(np.flatnonzero(run >= 3), 20, replace=False))
    s = torch.as_tensor(data.observations[pick])
    with torch.no_grad():
        for k in range(3):
            s, r, _ = world.predict_mean(s, torch.as_tensor(data.actions[pick + k]))
    per_start = (s - torch.as_tensor(data.next_observations[pick + 2])).abs().mean(1).numpy()
    assert e["starts"] == 20 and e["s_mae"] == pytest.approx(per_start.mean(), rel=1e-6)
    assert e["s_median"] == pytest.approx(np.median(per_start), rel=1e-6)
    assert e["s_p90"] == pytest.approx(np.quantile(per_start, 0.9), rel=1e-6)
    assert e["r_mae"] == pytest.approx((r - torch.as_tensor(data.rewards[pick + 2])).abs().mean().item(), rel=1e-6)
    # diverged: the share of starts with an error above k standard deviations in some dimension
    err = (s - torch.as_tensor(data.next_observations[pick + 2])).abs()
    sigma = torch.as_tensor(data.next_observations.std(0))
    for k in (0.01, 0.5, 1e6):
        share = ((err / sigma).amax(1) > k).float().mean().item()
        assert open_loop_errors(world, data, 3, 20, 0, torch.device("cpu"), diverged=k)["diverged"] == pytest.approx(
            share, abs=1e-6)
    assert open_loop_errors(world, data, 3, 20, 0, torch.device("cpu"), diverged=1e6)["diverged"] == 0
    assert open_loop_errors(world, data, 3, 20, 0, torch.device("cpu"), diverged=1e-9)["diverged"] == 1


def test_eval_model_writes_tables_plot_json_and_a_run_folder(setup):
    out, js = setup["dir"] / "eval", setup["dir"] / "eval.json"
    res = runner.invoke(app, ["eval-model", f"CRL={setup['crl']}", f"MLP={setup['mlp']}", "--data", str(setup["low"]),
                              "--other", str(setup["other"]), "--horizons", "1,2,5", "--starts", "30", "-o", str(out),
                              "--json", str(js)])
    assert res.exit_code == 0, res.stderr
    rows = list(csv.DictReader((out / "results.csv").read_text().splitlines()))
    assert len(rows) == 2 * 2 * (1 + 3)  # worlds x splits x (one-step + horizons)
    assert {r["kind"] for r in rows} == {"MOOD-CRL (delta)", "MLP"}
    assert all(float(r["s_mae"]) > 0 for r in rows)
    assert (out / "results.png").stat().st_size > 1000 and "| CRL |" in (out / "results.md").read_text()
    ol = [r for r in rows if r["measure"] == "open_loop"]
    assert all(0 < float(r["s_median"]) <= float(r["s_p90"]) for r in ol)
    assert "| CRL | other |" in (out / "results.md").read_text()  # the medians' table
    blob = json.loads(js.read_text())
    assert len(blob["rows"]) == len(rows) and blob["provenance"]["stage"] == "eval-model"
    assert (setup["dir"] / "eval_run" / "result.json").is_file()


def test_eval_model_drops_the_horizons_no_run_covers(setup, tmp_path):
    """A horizon longer than every run of consecutive steps is left out with one line; the others are scored."""
    out = tmp_path / "out"
    res = runner.invoke(app, ["eval-model", str(setup["crl"]), "--data", str(setup["low"]), "--other",
                              str(setup["other"]), "--horizons", "1,3,5000", "--starts", "5", "--rows", "50",
                              "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "horizon(s) 5000 dropped: no run of consecutive steps" in res.output
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert sorted({int(r["horizon"]) for r in rows if r["measure"] == "open_loop"}) == [1, 3]
    assert {r["step"] for r in rows if r["measure"] == "open_loop"} == {"fused"}  # 5 starts: auto's kernels
    assert "5000" not in (out / "results.md").read_text()


def test_eval_model_bad_inputs(setup, tmp_path):
    base = ["--data", str(setup["low"]), "--other", str(setup["other"])]
    out = tmp_path / "out"
    check(["eval-model", str(tmp_path / "missing.pt"), *base, "-o", str(out)], "", out)
    check(["eval-model", str(setup["crl"]), *base, "--horizons", "5000", "-o", str(out)], "longer than any", out)
    check(["eval-model", str(setup["crl"]), *base, "--horizons", "0", "-o", str(out)], "positive", out)
    check(["eval-model", str(setup["crl"]), *base, "--step", "turbo", "-o", str(out)], "unknown --step", out)
    check(["eval-model", f"A={setup['crl']}", f"A={setup['mlp']}", *base, "-o", str(out)], "repeat", out)
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    check(["eval-model", str(setup["crl"]), *base, "-o", str(afile)], "is a file", None)
    hopper = tmp_path / "hopper.h5"
    run_collect(CollectConfig(env="Hopper-v5", episodes=20, output=str(hopper), seed=0, quiet=True))
    check(["eval-model", str(setup["crl"]), "--data", str(hopper), "--other", str(setup["other"]), "-o", str(out)],
          "was fitted on InvertedPendulum-v5", out)
