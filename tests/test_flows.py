import torch

from mood_cli.graphs.format import load_graph
from mood_cli.models.flows import TupleFlow
from mood_cli.models.layers import standardization

from .conftest import IP_GRAPH


def reachability(A: torch.Tensor) -> torch.Tensor:
    """R[i, j]: a directed path j -> ... -> i exists (or i == j)."""
    R = A.clone()
    for _ in range(len(A)):
        R = R | ((R.float() @ R.float()) > 0)
    return R


def test_jacobian_is_zero_wherever_the_graph_has_no_directed_path():
    torch.manual_seed(0)
    A = load_graph(IP_GRAPH).adjacency()
    flow = TupleFlow(10, A, transforms=5, hidden=(32, 32))
    with torch.no_grad():  # make every layer non-trivial
        for p in flow.parameters():
            p.add_(0.3 * torch.randn_like(p))
    R = reachability(A)
    for _ in range(3):
        x = torch.randn(10)
        J = torch.autograd.functional.jacobian(lambda v: flow.encode(v[None])[0], x)
        assert (J[~R].abs() < 1e-7).all(), "dependency outside the causal graph"
        assert (J[R & ~torch.eye(10, dtype=torch.bool)].abs() > 0).float().mean() > 0.5
        Jinv = torch.autograd.functional.jacobian(lambda v: flow.decode(v[None])[0], flow.encode(x[None])[0])
        assert (Jinv[~R].abs() < 1e-6).all()


def test_inverse_round_trip_and_data_space_density():
    torch.manual_seed(1)
    x = torch.randn(256, 10) * torch.linspace(0.1, 5, 10) + 3
    mean, std = standardization(x)
    flow = TupleFlow(10, load_graph(IP_GRAPH).adjacency(), hidden=(16,), mean=mean, std=std)
    assert flow.passes == 4
    assert torch.allclose(flow.decode(flow.encode(x)), x, atol=1e-4)
    # data-space log density = standardised density - sum(log std)
    z = flow.standardize(x)
    assert torch.allclose(flow.log_prob(x), flow.log_prob_standardized(z) - std.log().sum(), atol=1e-5)


def test_constant_feature_does_not_break_standardisation():
    x = torch.randn(100, 3)
    x[:, 1] = 7.0
    mean, std = standardization(x)
    assert std[1] == 1 and torch.isfinite((x - mean) / std).all()


def test_dense_flow_has_full_passes_and_checkpoint_round_trip():
    flow = TupleFlow(6, None, transforms=2, hidden=(8,))
    assert flow.passes == 6
    again = TupleFlow.from_checkpoint(flow.to_checkpoint())
    x = torch.randn(4, 6)
    assert torch.equal(again.encode(x), flow.encode(x))


def test_min_slope_bounds_every_layers_scale_and_matches_zuko():
    """With ``min_slope``, every layer's log-scale stays within +-log(1/min_slope) however large the raw
    scale, so one layer's inverse multiplies a deviation by at most 1/min_slope; mood's own passes (encode,
    decode, per-coordinate density) agree with zuko's transform built with the same slope."""
    import math

    torch.manual_seed(0)
    A = torch.eye(6, dtype=torch.bool)
    A[3:, :3] = True
    flow = TupleFlow(6, A, transforms=3, hidden=(16,), min_slope=0.1)
    with torch.no_grad():
        for p in flow.parameters():
            p.mul_(40)  # raw scales far beyond the bound
    x = torch.randn(64, 6) * 3
    plain = TupleFlow(6, A, transforms=3, hidden=(16,), min_slope=0.1)  # untouched weights: an exact round trip
    assert torch.allclose(plain.decode(plain.encode(x)), x, atol=1e-4)
    u, trace = flow.encode_trace(x)
    bound = math.log(10)
    assert all(ls.abs().max() < bound for _, ls in trace) and max(ls.abs().max() for _, ls in trace) > 0.9 * bound
    assert torch.allclose(u, flow.flow().transform(flow.standardize(x)), atol=1e-4)
    assert torch.allclose(flow.log_prob_parts(x).sum(-1), flow.log_prob(x), atol=1e-3)
    again = TupleFlow.from_checkpoint(flow.to_checkpoint())
    assert again.config["min_slope"] == 0.1 and torch.equal(again.encode(x), u)
