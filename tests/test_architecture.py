"""The package's shape: layered imports without cycles, a torch-free CLI start, short functions, explicit exports."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT

PACKAGE = ROOT / "mood_cli"
LAYERS = ("core", "data", "envs", "graphs", "models", "agents", "stages", "cli")
LEAVES = {"mood_cli.paper", "mood_cli._version"}  # import nothing of the package; anyone may import them
MAX_LINES = 60


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str) -> set[str]:
    """The package modules ``name`` imports (absolute imports; ``from pkg import sub`` counts as ``pkg.sub``)."""
    out = set()
    for node in ast.walk(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{name} uses a relative import: imports inside the package are absolute"
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in out if m in MODULES and m != name}


GRAPH = {name: imports_of(name) for name in MODULES}


def layer(name: str) -> int | None:
    parts = name.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def test_the_import_graph_is_a_dag():
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(GRAPH[node]):
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*path[path.index(nxt):], nxt]))
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for name in MODULES:
        if name not in state:
            visit(name, [name])


def test_every_import_goes_left_to_right_in_the_layer_order():
    wrong = []
    for name, deps in GRAPH.items():
        for dep in deps:
            if name in LEAVES:
                wrong.append(f"{name} (a leaf) imports {dep}")
            elif dep in LEAVES or dep == "mood_cli" or layer(name) is None:  # the root and __main__ sit above all
                continue
            elif layer(dep) is None or layer(dep) > layer(name):
                wrong.append(f"{name} ({LAYERS[layer(name)]}) imports {dep}")
    assert not wrong, "\n".join(wrong)
    assert layer("mood_cli.stages.configs") == LAYERS.index("stages")  # the check sees the layers at all


HEAVY = ("torch", "zuko", "mujoco")
PROBE = ("import json, sys, runpy\n"
         "sys.argv = ['mood'] + sys.argv[1:]\n"
         "try:\n    {run}\nexcept SystemExit:\n    pass\n"
         "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {heavy})))")


@pytest.mark.parametrize("run", ["import mood_cli", "import mood_cli.stages.configs, mood_cli.agents.configs",
                                 "from mood_cli.cli import main; main()"])
def test_startup_imports_no_torch_zuko_or_mujoco(run):
    args = ["--help"] if "main" in run else []
    proc = subprocess.run([sys.executable, "-c", PROBE.format(run=run, heavy=set(HEAVY)), *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert loaded == [], f"{run} imported {loaded}"
    if args:
        assert "train-policy" in proc.stdout  # the help was printed


def test_no_function_is_longer_than_60_lines():
    long = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES:
                    long.append(f"{name}.{node.name}: {n} lines")
    assert not long, "split these into named steps:\n" + "\n".join(long)


def test_every_module_declares_all():
    missing = [name for name, path in MODULES.items()
               if not any(isinstance(n, ast.Assign | ast.AnnAssign) and "__all__" in ast.unparse(n).split("=")[0]
                          for n in ast.parse(path.read_text()).body)]
    assert not missing, f"modules without __all__: {missing}"
