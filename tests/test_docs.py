"""The documentation site (mkdocs.yml): its strict build fails on a broken link or an unknown API reference,
the API pages cover every stage config, world class and algorithm config, and README.md stays short with
working links. scripts/test.sh builds the real site; these tests build throwaway copies."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
mkdocs = pytest.importorskip("mkdocs", reason="needs the docs extra: pip install -e '.[docs]'")


def build(config: Path, site: Path) -> subprocess.CompletedProcess:
    # never --quiet: mkdocs 1.6 then stops counting warnings and --strict passes a broken link
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})


def one_page_site(tmp_path: Path, text: str) -> Path:
    """The real mkdocs.yml (theme, extensions, mkdocstrings) over a docs folder holding one page."""
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text(text)
    (docs / "_ext").symlink_to(ROOT / "docs" / "_ext")  # the griffe extension, named relative to the config
    config = tmp_path / "mkdocs.yml"
    config.write_text(f"INHERIT: {ROOT / 'mkdocs.yml'}\ndocs_dir: {docs}\nnav: [index.md]\n")
    return config


def test_a_page_with_a_good_link_and_an_api_reference_builds(tmp_path):
    config = one_page_site(tmp_path, "# Page\n\n[the top](#page)\n\n::: mood_cli.agents.configs.PPOConfig\n")
    proc = build(config, tmp_path / "site")
    assert proc.returncode == 0, proc.stderr[-2000:]
    html = (tmp_path / "site" / "index.html").read_text()
    assert "Clip range epsilon of the surrogate objective." in html  # a field's option help, by the extension


@pytest.mark.parametrize("text, needle", [
    ("# Page\n\n[a page](missing.md)\n", "missing.md"),
    ("# Page\n\n[an anchor](#no-such-heading)\n", "no-such-heading"),
    ("# Page\n\n::: mood_cli.stages.configs.NoSuchConfig\n", "NoSuchConfig"),
])
def test_a_broken_link_or_an_unknown_reference_fails_the_strict_build(tmp_path, text, needle):
    proc = build(one_page_site(tmp_path, text), tmp_path / "site")
    assert proc.returncode != 0 and needle in proc.stderr


def api_text() -> str:
    return "\n".join(p.read_text() for p in (ROOT / "docs" / "api").glob("*.md"))


def test_the_api_pages_cover_every_stage_config_world_and_algorithm_config():
    from mood_cli.agents.configs import ALGO_CONFIGS
    from mood_cli.stages import configs

    text = api_text()
    wanted = [n for n in configs.__all__ if n.endswith("Config")] + [c.__name__ for c in ALGO_CONFIGS.values()]
    wanted += ["WorldModel", "FlowWorld", "MLPWorld", "MopoWorld", "ModelEnv", "WorldEnv", "world_from_checkpoint"]
    wanted += [f"run_{stage}" for stage in ("collect", "split", "fit_flow", "fit_mapper", "train_policy",
                                            "evaluate", "report", "eval_model", "counterfactual")]
    missing = [n for n in wanted if not re.search(rf"\b{n}\b", text)]
    assert not missing, missing


def test_every_docs_page_is_in_the_nav_and_opens_with_a_short_summary():
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in sorted((ROOT / "docs").rglob("*.md")):
        rel = page.relative_to(ROOT / "docs").as_posix()
        assert rel in nav, f"{rel} is not in mkdocs.yml's nav"
        lines = page.read_text().splitlines()
        assert lines[0].startswith("# "), rel
        summary = []
        for line in lines[2:]:
            if not line.strip():
                break
            summary.append(line)
        assert 1 <= len(summary) <= 5, f"{rel}: its opening summary has {len(summary)} lines (at most 5)"


def test_the_readme_is_short_and_its_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 130
    setup = [line.split("#")[0].strip() for line in text.split("```bash", 1)[1].split("```", 1)[0].splitlines()]
    assert [c for c in setup if c] == ["bash examples/inverted_pendulum.sh", "bash scripts/test.sh"]
    for target in re.findall(r"\]\(([^)#\s]+)[^)]*\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_built_site_folder_is_ignored_by_git():
    proc = subprocess.run(["git", "check-ignore", "-q", "site/index.html"], cwd=ROOT)
    assert proc.returncode == 0
