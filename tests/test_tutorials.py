"""Every code block of the tutorials (docs/tutorials/*.md), run at a tiny budget, so that they cannot rot.

The pages run in the order of mkdocs.yml's nav, in one temporary folder that they share (the later pages use
the first page's ``runs/ip/``), with the repository's ``.venv``, ``graphs``, ``workflow``, ``scripts``,
``examples`` and ``bench`` linked in, so a command runs there as it does from the repository root. Blocks,
in page order:

- a block with a title (```` ```python title="my_envs.py" ````) is a file: it is written under that name;
- ```` ```bash ````: each command, after the budget rule below, in turn: a ``mood ...`` command through
  the ``mood`` command line in this process (``typer``'s test runner: the same parsing, stages and exit
  code, without a torch import per command), any other by ``bash -euo pipefail`` with ``.venv/bin`` first
  on the PATH; a command of ``NOT_RUN`` (it needs a Slurm cluster or data mood cannot make) is left out;
- ```` ```python ````: run by the project's Python after the budget rule; a block that imports a package mood
  does not depend on (``OPTIONAL``) runs in its own test, skipped where that package is missing;
- any other block (``yaml``, ``text``) is not run.

The budget rule (``tiny``): every ``mood`` command gets ``--threads 1``; ``collect`` and ``split`` divide
their episode counts and ranges by 10 (``--episodes 3000`` -> 300, ``--episodes 0:200`` -> ``0:20``,
``--quality low`` / ``medium``, the paper's episodes [0, 2000) / [2000, 3000), -> ``--episodes 0:200`` /
``200:300``); ``fit-flow`` and ``fit-mapper`` run ``--epochs 2``; ``train-policy`` runs ``--episodes 8`` in
batches of 4 with an evaluation of 2 episodes every 4 and at most 50 steps an episode; ``evaluate``
plays 3 episodes and ``report`` 2 random-policy ones; ``counterfactual`` takes ``--rows 50``; snakemake
runs ``--cores 1``; Python's ``total_timesteps=N`` becomes 256. Every block must exit 0, and each page's
test checks the files the page says it writes.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "tutorials"
LINKED = (".venv", "graphs", "workflow", "scripts", "examples", "bench")
NOT_RUN = ("--profile workflow/profiles/slurm", "~/.minari")
OPTIONAL = ("stable_baselines3",)

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (ROOT / ".venv" / "bin" / "mood").exists(), reason="needs scripts/setup.sh")]


def nav_order() -> list[str]:
    return re.findall(r"tutorials/(\w+)\.md", (ROOT / "mkdocs.yml").read_text())


def blocks(page: str) -> list[tuple[str, str | None, str]]:
    """(language, title or None, text) of each fenced block of a tutorial page, in order."""
    found, lines, i = [], (PAGES / f"{page}.md").read_text().splitlines(), 0
    while i < len(lines):
        m = re.match(r"^```(\w*)(.*)$", lines[i])
        if not m:
            i += 1
            continue
        j = lines.index("```", i + 1)
        title = re.search(r'title="([^"]+)"', m.group(2))
        found.append((m.group(1), title.group(1) if title else None, "\n".join(lines[i + 1:j]) + "\n"))
        i = j + 1
    return found


def tenth(match: re.Match) -> str:
    value = match.group(2)
    if ":" in value:
        a, b = value.split(":")
        return f"{match.group(1)}{int(a) // 10}:{int(b) // 10}"
    return f"{match.group(1)}{max(1, int(value) // 10)}"


def set_option(cmd: str, flag: str, value: str) -> str:
    """``flag value`` in place of the command's own, or appended where it has none."""
    if re.search(rf"{flag}[ =]\S+", cmd):
        return re.sub(rf"{flag}[ =]\S+", f"{flag} {value}", cmd)
    return f"{cmd} {flag} {value}"


def tiny_mood(cmd: str) -> str:
    """The budget rule for one ``mood ...`` command line."""
    cmd = re.sub(r"^mood (?!--threads)", "mood --threads 1 ", cmd)
    stage = re.match(r"mood --threads \d+ (\S+)", cmd).group(1)
    if stage in ("collect", "split"):
        cmd = cmd.replace("--quality low", "--episodes 0:2000").replace("--quality medium", "--episodes 2000:3000")
        cmd = re.sub(r"(--episodes[ =])(\d+(?::\d+)?)", tenth, cmd)
    elif stage in ("fit-flow", "fit-mapper"):
        cmd = set_option(cmd, "--epochs", "2")
    elif stage == "train-policy":
        for flag, value in (("--episodes", "8"), ("--batch-episodes", "4"), ("--eval-every", "4"),
                            ("--eval-episodes", "2"), ("--max-steps", "50")):
            cmd = set_option(cmd, flag, value)
    elif stage == "evaluate":
        cmd = set_option(cmd, "--episodes", "3")
    elif stage == "report" and "--grid" not in cmd:
        cmd = set_option(cmd, "--random-episodes", "2")
    elif stage == "counterfactual":
        cmd = set_option(cmd, "--rows", "50")
    return cmd


def tiny_bash(text: str) -> str:
    commands = []
    for line in text.replace("\\\n", " ").splitlines():
        code = line.split(" #")[0].strip() if not line.lstrip().startswith("#") else ""
        if not code or any(s in code for s in NOT_RUN):
            continue
        if code.startswith("mood "):
            code = tiny_mood(code)
        elif "snakemake" in code:
            code = re.sub(r"--cores \d+", "--cores 1", code)
        commands.append(code)
    return "\n".join(commands) + "\n"


def tiny_python(text: str) -> str:
    return re.sub(r"total_timesteps=[\d_]+", "total_timesteps=256", text)


def optional_of(text: str) -> str | None:
    return next((m for m in OPTIONAL if re.search(rf"^\s*(from|import) {m}\b", text, re.M)), None)


def run_page(page: str, work: Path, optional: bool = False) -> list[str]:
    """Run a page's blocks in ``work``; with ``optional`` only its blocks that need an optional package
    (the others having run before). Returns the commands and scripts it ran."""
    env = {**os.environ, "PATH": f"{work / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}",
           "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    ran = []
    for lang, title, text in blocks(page):
        if title:
            (work / title).write_text(text)
            continue
        if lang == "bash" and not optional:
            steps = [(c, None) if c.startswith("mood ") else (c, ["bash", "-euo", "pipefail", "-c"])
                     for c in tiny_bash(text).splitlines()]
        elif lang == "python" and bool(optional_of(text)) == optional:
            steps = [(tiny_python(text), [sys.executable, "-c"])]
        else:
            continue
        for script, argv in steps:
            if argv is None:
                mood(script, work, page)
            else:
                proc = subprocess.run([*argv, script], cwd=work, env=env, capture_output=True, text=True,
                                      timeout=300)
                assert proc.returncode == 0, f"{page}.md:\n{script}\nstdout:\n{proc.stdout[-2000:]}\n" \
                                             f"stderr:\n{proc.stderr[-3000:]}"
            ran.append(script)
    return ran


def mood(command: str, work: Path, page: str) -> None:
    """One ``mood ...`` command line, run by the ``mood`` command line in this process from ``work``."""
    from typer.testing import CliRunner

    from mood_cli.cli.app import app

    here = Path.cwd()
    os.chdir(work)
    try:
        result = CliRunner().invoke(app, shlex.split(command)[1:])
    finally:
        os.chdir(here)
    assert result.exit_code == 0, f"{page}.md: {command}\n{result.output[-3000:]}\n{result.exception!r}"


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("tutorials")
    for name in LINKED:
        (folder / name).symlink_to(ROOT / name)
    return folder


@pytest.fixture(scope="module")
def pipeline(work) -> Path:
    run_page("pipeline", work)
    return work


def test_the_rule_shrinks_the_budgets_and_leaves_the_rest():
    assert tiny_mood("mood collect --env Hopper-v5 --episodes 3000 -o d.h5") == \
        "mood --threads 1 collect --env Hopper-v5 --episodes 300 -o d.h5"
    assert tiny_mood("mood split d.h5 --quality medium -o m.h5") == \
        "mood --threads 1 split d.h5 --episodes 200:300 -o m.h5"
    assert tiny_mood("mood split d.h5 --episodes 0:200 -o l.h5").endswith("--episodes 0:20 -o l.h5")
    assert tiny_mood("mood fit-flow l.h5 --epochs 2000 -o f.pt").endswith("--epochs 2 -o f.pt")
    assert "--episodes 8 " in tiny_mood("mood train-policy --world w.pt --episodes 5000 -o p.pt")
    assert tiny_bash("mood graph check g.yaml   # a comment\nmood split ~/.minari/x -o y.h5\n") == \
        "mood --threads 1 graph check g.yaml\n"
    assert tiny_python("model.learn(total_timesteps=50_000)") == "model.learn(total_timesteps=256)"


def test_every_tutorial_in_the_nav_has_a_test():
    assert sorted(nav_order()) == sorted(p.stem for p in PAGES.glob("*.md"))
    assert nav_order()[0] == "pipeline"  # the others use its runs/ip/
    tested = {"pipeline", "own_env", "rl_libraries", "counterfactual_queries", "cluster"}
    assert set(nav_order()) == tested


def test_the_pipeline_tutorial(pipeline):
    r = pipeline / "runs" / "ip"
    for name in ("data.h5", "low.h5", "medium.h5", "flow.pt", "world.pt", "policy.pt", "eval.json", "cf.h5",
                 "report/learning_curve.png", "report/results.md", "eval-model/results.md"):
        assert (r / name).is_file(), name
    for stage in ("data", "flow", "world", "policy"):
        assert (r / stage / "config.yaml").is_file() and (r / stage / "metrics.csv").is_file()


def test_the_own_env_tutorial(work):
    assert run_page("own_env", work)
    for name in ("my_envs.py", "pm_complete.yaml", "walker.png", "my_walker.yaml", "pm-policy.pt", "d4rl.h5",
                 "d4rl-low.h5", "d4rl-mlp.pt"):
        assert (work / name).is_file(), name


def test_the_rl_libraries_tutorial_without_its_optional_blocks(pipeline):
    ran = run_page("rl_libraries", pipeline)
    assert any("mood/World-v0" in s and "make_vec" not in s for s in ran)
    assert any("make_vec" in s for s in ran) and any("world.step" in s for s in ran)


@pytest.mark.parametrize("package", OPTIONAL)
def test_the_tutorial_blocks_that_need_an_optional_package(pipeline, package):
    if importlib.util.find_spec(package) is None:
        pytest.skip(f"{package} is not installed (not a dependency of mood)")
    for page in nav_order():
        run_page(page, pipeline, optional=True) if any(optional_of(t) == package for _, _, t in blocks(page)) \
            else None
    assert (pipeline / "runs" / "ip" / "sb3-ppo.zip").is_file()


def test_the_counterfactual_tutorial(pipeline):
    assert len(run_page("counterfactual_queries", pipeline)) == 5  # 4 commands and the script
    for name in ("cf-random.h5", "cf-random.json", "cf-policy.h5", "what-if.h5", "int-random.h5"):
        assert (pipeline / "runs" / "ip" / name).is_file(), name


def test_the_cluster_tutorial(work):
    ran = run_page("cluster", work)
    assert not any("slurm" in s for s in ran)
    tiny = work / "runs" / "tiny"
    archive = work / "runs" / "tiny-archive"
    assert (tiny / "report" / "results.md").is_file() and (archive / "report" / "results.md").is_file()
    assert not list(archive.rglob("*.pt")) and not list(archive.rglob("*.h5"))  # logs only
