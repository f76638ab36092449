"""``observers.optim`` against ``torch.optim`` (the oracle): equal parameters bit for bit, state dicts
that load both ways, clear refusals, and no ``torch._dynamo`` import."""

from __future__ import annotations

import copy
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torch import nn

from dpp.errors import TrainingError
from observers.optim import SGD, Adam

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


class _LSTMHead(nn.Module):
    """A small two-layer LSTM and an MLP head, like the observer's network."""

    def __init__(self) -> None:
        super().__init__()
        self.lstm = nn.LSTM(3, 6, num_layers=2, batch_first=True)
        self.head = nn.Sequential(nn.Linear(6, 5), nn.Tanh(), nn.Linear(5, 4))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.lstm(x)[0])


def _net(dtype: torch.dtype) -> nn.Module:
    torch.manual_seed(7)
    return _LSTMHead().to(dtype)


def _batches(n: int, dtype: torch.dtype, seed: int = 11) -> list[tuple[torch.Tensor, torch.Tensor]]:
    g = torch.Generator().manual_seed(seed)
    return [(torch.randn(4, 5, 3, generator=g, dtype=dtype), torch.randint(0, 4, (4 * 5,), generator=g)) for _ in range(n)]


def _train(net: nn.Module, opt, batches, clip: float = 0.0, lr_at: dict[int, float] | None = None) -> None:
    for i, (x, y) in enumerate(batches):
        if lr_at and i in lr_at:
            for group in opt.param_groups:
                group["lr"] = lr_at[i]
        loss = nn.functional.cross_entropy(net(x).reshape(-1, 4), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if clip:
            nn.utils.clip_grad_norm_(net.parameters(), clip)
        opt.step()


def _assert_same_params(a: nn.Module, b: nn.Module) -> None:
    for (name, p), (_, q) in zip(a.named_parameters(), b.named_parameters()):
        assert p.dtype == q.dtype
        assert torch.equal(p, q), f"{name}: max difference {(p - q).abs().max().item():.3g}"


def _assert_same_state(ours: dict, theirs: dict) -> None:
    assert ours["param_groups"] == theirs["param_groups"]
    assert ours["state"].keys() == theirs["state"].keys()
    for k in ours["state"]:
        a, b = ours["state"][k], theirs["state"][k]
        assert a.keys() == b.keys(), k
        for name in a:
            assert a[name].dtype == b[name].dtype and torch.equal(a[name], b[name]), (k, name)


def _through_file(state: dict) -> dict:
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


ADAM_CASES = [
    {},
    {"lr": 3e-3, "betas": (0.8, 0.99), "eps": 1e-6},
    {"weight_decay": 0.05, "amsgrad": True},
    {"weight_decay": 0.05, "decoupled_weight_decay": True},
    {"maximize": True},
]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("kwargs", ADAM_CASES, ids=lambda k: ",".join(k) or "defaults")
def test_adam_matches_torch_bit_for_bit_after_50_steps(dtype, kwargs):
    ours_net, torch_net = _net(dtype), _net(dtype)
    _assert_same_params(ours_net, torch_net)
    ours = Adam(ours_net.parameters(), **kwargs)
    theirs = torch.optim.Adam(torch_net.parameters(), **kwargs)
    batches = _batches(50, dtype)
    # clipping (as the observer does) and a learning-rate change through param_groups half way
    _train(ours_net, ours, batches, clip=1.0, lr_at={25: 5e-4})
    _train(torch_net, theirs, batches, clip=1.0, lr_at={25: 5e-4})
    _assert_same_params(ours_net, torch_net)
    _assert_same_state(ours.state_dict(), theirs.state_dict())
    # the run moved the parameters (the comparison is not between two untouched networks)
    assert not torch.equal(next(ours_net.parameters()), next(_net(dtype).parameters()))


def test_adam_skips_parameters_without_gradient_like_torch():
    nets = [_net(torch.float32) for _ in range(2)]
    opts = [Adam(nets[0].parameters(), lr=1e-2), torch.optim.Adam(nets[1].parameters(), lr=1e-2)]
    for net, opt in zip(nets, opts):
        for i, (x, y) in enumerate(_batches(12, torch.float32)):
            net.head[2].weight.requires_grad_(i % 3 != 0)  # some steps leave one parameter out
            opt.zero_grad(set_to_none=True)
            nn.functional.cross_entropy(net(x).reshape(-1, 4), y).backward()
            opt.step()
    _assert_same_params(*nets)
    _assert_same_state(opts[0].state_dict(), opts[1].state_dict())


SGD_CASES = [
    {"lr": 0.1},
    {"lr": 0.05, "momentum": 0.9},
    {"lr": 0.05, "momentum": 0.9, "nesterov": True, "weight_decay": 0.01},
    {"lr": 0.05, "momentum": 0.5, "dampening": 0.1, "maximize": True},
]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("kwargs", SGD_CASES, ids=lambda k: ",".join(k))
def test_sgd_matches_torch_bit_for_bit_after_50_steps(dtype, kwargs):
    ours_net, torch_net = _net(dtype), _net(dtype)
    ours = SGD(ours_net.parameters(), **kwargs)
    theirs = torch.optim.SGD(torch_net.parameters(), **kwargs)
    batches = _batches(50, dtype)
    _train(ours_net, ours, batches, clip=1.0)
    _train(torch_net, theirs, batches, clip=1.0)
    _assert_same_params(ours_net, torch_net)
    _assert_same_state(ours.state_dict(), theirs.state_dict())


def test_plain_sgd_is_the_literal_gradient_step():
    # independent oracle: θ − lr ∇L computed by hand
    w = torch.tensor([1.0, -2.0, 0.5], requires_grad=True)
    opt = SGD([w], lr=0.1)
    (w**2).sum().backward()
    opt.step()
    assert torch.allclose(w.detach(), torch.tensor([1.0, -2.0, 0.5]) * (1 - 0.2), atol=0, rtol=1e-7)


def test_adam_first_steps_match_the_formula():
    # independent oracle: Kingma & Ba's update written out in float64 for a quadratic loss
    w0 = torch.tensor([0.3, -1.2], dtype=torch.float64)
    w = w0.clone().requires_grad_(True)
    opt = Adam([w], lr=0.1, betas=(0.9, 0.99), eps=1e-8)
    m = torch.zeros(2, dtype=torch.float64)
    v = torch.zeros(2, dtype=torch.float64)
    ref = w0.clone()
    for t in range(1, 4):
        opt.zero_grad()
        (3 * w**2).sum().backward()
        opt.step()
        g = 6 * ref
        m = 0.9 * m + 0.1 * g
        v = 0.99 * v + 0.01 * g * g
        ref = ref - 0.1 * (m / (1 - 0.9**t)) / ((v / (1 - 0.99**t)).sqrt() + 1e-8)
    assert torch.allclose(w.detach(), ref, rtol=1e-12, atol=0)


@pytest.mark.parametrize("direction", ["ours->torch", "torch->ours"])
@pytest.mark.parametrize("kind", ["adam", "adam-amsgrad", "sgd-momentum"])
def test_state_dict_round_trip_both_ways(direction, kind):
    make = {
        "adam": (lambda ps, cls: cls(ps, lr=2e-3)),
        "adam-amsgrad": (lambda ps, cls: cls(ps, lr=2e-3, amsgrad=True, weight_decay=0.01)),
        "sgd-momentum": (lambda ps, cls: cls(ps, lr=0.05, momentum=0.9)),
    }[kind]
    torch_cls = torch.optim.SGD if kind.startswith("sgd") else torch.optim.Adam
    ours_cls = SGD if kind.startswith("sgd") else Adam
    first_cls, second_cls = (ours_cls, torch_cls) if direction == "ours->torch" else (torch_cls, ours_cls)
    batches = _batches(20, torch.float32)

    net = _net(torch.float32)
    first = make(net.parameters(), first_cls)
    _train(net, first, batches[:10])
    saved = _through_file(first.state_dict())  # weights_only=True reads it
    net_copy = copy.deepcopy(net)
    second = make(net_copy.parameters(), second_cls)
    second.load_state_dict(saved)
    _assert_same_state(second.state_dict(), first.state_dict())
    # both continue identically: the moments and step counters travelled
    _train(net, first, batches[10:])
    _train(net_copy, second, batches[10:])
    _assert_same_params(net, net_copy)
    if second_cls is ours_cls:  # our load copies: stepping did not change the dict it was loaded from
        name = "momentum_buffer" if kind.startswith("sgd") else "exp_avg"
        assert not torch.equal(saved["state"][0][name], second.state_dict()["state"][0][name])


def test_loaded_state_takes_the_saved_hyperparameters_and_casts_to_the_parameter_dtype():
    net32 = _net(torch.float32)
    opt = Adam(net32.parameters(), lr=5e-3)
    _train(net32, opt, _batches(3, torch.float32))
    net64 = _net(torch.float64)
    other = Adam(net64.parameters(), lr=1.0)
    other.load_state_dict(opt.state_dict())
    assert other.param_groups[0]["lr"] == 5e-3
    state = other.state_dict()["state"][0]
    assert state["exp_avg"].dtype == torch.float64 and state["step"].dtype == torch.float32
    assert other.param_groups[0]["params"] == list(net64.parameters())


def test_a_state_from_an_older_torch_without_new_group_keys_loads():
    net = _net(torch.float32)
    opt = torch.optim.Adam(net.parameters())
    _train(net, opt, _batches(2, torch.float32))
    sd = opt.state_dict()
    for g in sd["param_groups"]:
        del g["decoupled_weight_decay"], g["fused"]
    for s in sd["state"].values():
        s["step"] = float(s["step"])  # torch < 1.12 stored a number
    ours = Adam(_net(torch.float32).parameters())
    ours.load_state_dict(sd)
    assert ours.state_dict()["param_groups"][0]["decoupled_weight_decay"] is False
    assert ours.state_dict()["state"][0]["step"].dtype == torch.float32


def test_refusals_name_the_problem():
    params = list(_net(torch.float32).parameters())
    with pytest.raises(TrainingError, match="lr must be >= 0"):
        Adam(params, lr=-1.0)
    with pytest.raises(TrainingError, match="tensor"):
        Adam(params, lr=torch.tensor(0.1))
    with pytest.raises(TrainingError, match=r"betas\[1\]"):
        Adam(params, betas=(0.9, 1.0))
    with pytest.raises(TrainingError, match="foreach"):
        Adam([{"params": params, "foreach": True}])
    with pytest.raises(TrainingError, match="empty parameter list"):
        Adam([])
    with pytest.raises(TrainingError, match="not a set"):
        Adam({params[0]})
    with pytest.raises(TrainingError, match="more than one parameter group"):
        Adam([{"params": params[:2]}, {"params": params[1:3]}])
    with pytest.raises(TrainingError, match="non-leaf"):
        Adam([params[0] * 2])
    with pytest.raises(TrainingError, match="Nesterov"):
        SGD(params, lr=0.1, nesterov=True)
    with pytest.raises(TrainingError, match="complex"):
        Adam([torch.zeros(2, dtype=torch.complex64, requires_grad=True)])


def test_load_state_dict_refuses_states_that_do_not_fit():
    net = _net(torch.float32)
    opt = torch.optim.Adam(net.parameters(), amsgrad=True)
    _train(net, opt, _batches(2, torch.float32))
    good = opt.state_dict()
    ours = Adam(_net(torch.float32).parameters(), amsgrad=True)
    with pytest.raises(TrainingError, match="parameter groups"):
        ours.load_state_dict({"state": {}, "param_groups": good["param_groups"] * 2})
    fewer = copy.deepcopy(good)
    fewer["param_groups"][0]["params"] = fewer["param_groups"][0]["params"][:-1]
    with pytest.raises(TrainingError, match="parameters"):
        ours.load_state_dict(fewer)
    wrong = copy.deepcopy(good)
    wrong["state"][0]["exp_avg"] = torch.zeros(3)
    with pytest.raises(TrainingError, match="shape"):
        ours.load_state_dict(wrong)
    missing = copy.deepcopy(good)
    del missing["state"][1]["max_exp_avg_sq"]
    with pytest.raises(TrainingError, match="max_exp_avg_sq"):
        ours.load_state_dict(missing)
    fused = copy.deepcopy(good)
    fused["param_groups"][0]["fused"] = True
    with pytest.raises(TrainingError, match="fused"):
        ours.load_state_dict(fused)
    with pytest.raises(TrainingError, match="not an optimiser state"):
        ours.load_state_dict({"weights": 1})
    # a refused load leaves the optimiser as it was
    assert ours.state == {} and ours.param_groups[0]["amsgrad"] is True


def test_zero_grad_clears_or_zeroes():
    w = torch.ones(3, requires_grad=True)
    opt = Adam([w])
    w.sum().backward()
    opt.zero_grad(set_to_none=False)
    assert w.grad is not None and torch.equal(w.grad, torch.zeros(3))
    opt.zero_grad()
    assert w.grad is None


def test_step_runs_without_grad_and_returns_the_closure_loss():
    w = torch.ones(2, requires_grad=True)
    opt = SGD([w], lr=0.5)

    def closure():
        opt.zero_grad()
        loss = (w**2).sum()
        loss.backward()
        return loss

    assert float(opt.step(closure).detach()) == 2.0
    assert torch.equal(w.detach(), torch.zeros(2)) and w.grad_fn is None


def test_the_module_never_imports_torch_dynamo():
    # torch.optim imports torch._dynamo (seconds); a fresh process tells whether anything here does
    code = (
        "import sys, io, torch\n"
        "from observers.optim import Adam, SGD\n"
        "net = torch.nn.Sequential(torch.nn.LSTM(3, 4, batch_first=True))\n"
        "for make in (lambda p: Adam(p, amsgrad=True), lambda p: SGD(p, lr=0.1, momentum=0.9)):\n"
        "    opt = make(net.parameters())\n"
        "    for _ in range(2):\n"
        "        opt.zero_grad(set_to_none=True)\n"
        "        net(torch.randn(2, 5, 3))[0].sum().backward()\n"
        "        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)\n"
        "        opt.step()\n"
        "    buf = io.BytesIO(); torch.save(opt.state_dict(), buf); buf.seek(0)\n"
        "    make(net.parameters()).load_state_dict(torch.load(buf, weights_only=True))\n"
        "print('dynamo imported:', 'torch._dynamo' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout
    assert "dynamo imported: False" in out
