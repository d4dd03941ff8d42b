from pathlib import Path

import pytest
import yaml

from mood_cli.core.errors import MoodError
from mood_cli.graphs.format import CausalGraph, load_graph

from .conftest import IP_GRAPH, ROOT


def test_shipped_graph_parses_and_builds_adjacency():
    g = load_graph(IP_GRAPH)
    assert g.variables[:5] == ["cart_x", "pole_angle", "cart_vel", "pole_angvel", "force"]
    assert g.variables[-1] == "reward" and len(g.variables) == 10
    A = g.adjacency()
    assert A.shape == (10, 10) and A.diag().all()
    i = g.variables.index
    assert A[i("next_cart_vel"), i("force")] and not A[i("force"), i("next_cart_vel")]
    assert A[i("reward"), i("next_pole_angle")] and not A[i("reward"), i("cart_x")]
    assert len(g.generations()) == 4  # states -> force -> next states -> reward
    g.check_dims(4, 1, "InvertedPendulum-v5")


def _graph(tmp_path: Path, body: dict) -> Path:
    p = tmp_path / "g.yaml"
    p.write_text(yaml.safe_dump(body))
    return p


BASE = {"state": ["x", "v"], "action": ["f"], "parents": {"next_x": ["x", "v"], "next_v": ["v", "f"],
                                                           "reward": ["next_x"]}}


@pytest.mark.parametrize("change, message", [
    ({"parents": {"next_x": ["next_v"], "next_v": ["next_x"]}}, "cycle"),
    ({"parents": {"next_x": ["y"]}}, "unknown parent 'y'"),
    ({"parents": {"next_y": ["x"]}}, "unknown variable 'next_y'"),
    ({"parents": {"next_x": ["x", "x"]}}, "duplicate edge"),
    ({"parents": {"next_x": ["next_x"]}}, "self-loop"),
    ({"parents": {"x": ["next_v"]}}, "backwards in time"),
    ({"parents": {}}, "no edges"),
    ({"state": ["x", "x"]}, "named twice"),
    ({"state": ["reward"]}, "reserved"),
])
def test_bad_graphs_are_refused_with_the_reason(tmp_path, change, message):
    with pytest.raises(MoodError, match=message):
        load_graph(_graph(tmp_path, {**BASE, **change}))


def test_dimension_mismatch_names_both_sides():
    g = CausalGraph.from_dict(BASE)
    with pytest.raises(MoodError, match="has 2 state and 1 action variables but env has 4 and 1"):
        g.check_dims(4, 1, "env")


def test_not_yaml_and_missing_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("state: [x\nparents: {")
    with pytest.raises(MoodError, match="not valid YAML"):
        load_graph(p)
    with pytest.raises(MoodError, match="does not exist"):
        load_graph(tmp_path / "nope.yaml")
    with pytest.raises(MoodError, match="missing key"):
        load_graph(_graph(tmp_path, {"state": ["x"]}))


def test_yaml_tags_cannot_run_code(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("state: !!python/object/apply:os.system ['echo hacked']\naction: [f]\nparents: {}\n")
    with pytest.raises(MoodError, match="not valid YAML"):
        load_graph(p)


def test_every_shipped_graph_is_valid():
    for path in sorted((ROOT / "graphs").glob("*.yaml")):
        assert load_graph(path).edges
