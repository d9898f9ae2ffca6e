"""wildsmoke.core.optim.Adam: torch.optim's arithmetic to the bit (that a stage fitting with it does not import
torch's compiler is tests/test_threads.py's, in a fresh interpreter)."""

import math

import pytest
import torch

from wildsmoke.core.optim import Adam


def _problem(seed: int) -> tuple[list[torch.Tensor], torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    weights = [torch.randn(5, 4, generator=gen), torch.randn(4, generator=gen), torch.randn(3, generator=gen)]
    return weights, torch.randn(16, 5, generator=gen)


def _loss(params: list[torch.Tensor], x: torch.Tensor, step: int) -> torch.Tensor:
    w, b, c = params
    loss = torch.tanh(x @ w + b).pow(2).mean()
    if step % 3:  # the third tensor has a gradient on two steps in three only
        loss = loss + (c * c.sin()).sum()
    return loss


def _run(make, lr_factors, seed: int = 0) -> list[torch.Tensor]:
    weights, x = _problem(seed)
    params = [w.clone().requires_grad_() for w in weights]
    opt, set_factor = make(params)
    for step, factor in enumerate(lr_factors):
        set_factor(opt, factor)
        opt.zero_grad()
        _loss(params, x, step).backward()
        opt.step()
    return [p.detach() for p in params]


@pytest.mark.parametrize("weight_decay", [0.0, 0.05])
def test_adam_matches_torch_bit_for_bit(weight_decay):
    def ours(params):
        groups = [{"params": params[:2], "lr": 0.03}, {"params": params[2:]}]
        return Adam(groups, lr=0.01, eps=1e-15, weight_decay=weight_decay), lambda o, f: None

    def theirs(params):
        groups = [{"params": params[:2], "lr": 0.03}, {"params": params[2:]}]
        return torch.optim.Adam(groups, lr=0.01, eps=1e-15, weight_decay=weight_decay), lambda o, f: None

    factors = [1.0] * 40
    for a, b in zip(_run(ours, factors), _run(theirs, factors)):
        assert torch.equal(a, b)


def test_decoupled_with_a_schedule_matches_adamw_and_lambdalr():
    def schedule(step: int) -> float:
        return 0.5 * (1.0 + math.cos(math.pi * step / 30))

    def ours(params):
        def set_factor(opt, step):
            opt.lr_factor = schedule(step)

        return Adam(params, lr=2e-3, weight_decay=0.01, decoupled=True), set_factor

    def theirs(params):
        opt = torch.optim.AdamW(params, lr=2e-3, weight_decay=0.01)
        scheduler = torch.optim.lr_scheduler.LambdaLR(opt, schedule)

        def set_factor(_, step):
            if step:
                scheduler.step()

        return opt, set_factor

    for a, b in zip(_run(ours, range(30)), _run(theirs, range(30))):
        assert torch.equal(a, b)


def test_copy_steps_independently_of_the_original():
    weights, x = _problem(1)
    params = [w.clone().requires_grad_() for w in weights]
    opt = Adam(params, lr=0.05)
    _loss(params, x, 1).backward()
    opt.step()
    before = {id(p): {k: (v.clone() if torch.is_tensor(v) else v) for k, v in s.items()} for p, s in opt.state.items()}
    twins = [p.detach().clone().requires_grad_() for p in params]
    copy = opt.copy_to(twins)
    for _ in range(3):
        copy.zero_grad()
        _loss(twins, x, 1).backward()
        copy.step()
    for p, state in opt.state.items():  # the original's moments and counts did not move
        assert state["step"] == before[id(p)]["step"] == 1
        assert torch.equal(state["exp_avg"], before[id(p)]["exp_avg"])
        assert torch.equal(state["exp_avg_sq"], before[id(p)]["exp_avg_sq"])
    assert all(copy.state[t]["step"] == 4 for t in twins)
    with pytest.raises(ValueError, match="2 tensors for an optimiser over 3"):
        opt.copy_to(twins[:2])


def test_a_zero_gradient_leaves_the_tensor_and_a_huge_one_moves_it_about_the_rate():
    still, moved = torch.ones(4, requires_grad=True), torch.ones(4, requires_grad=True)
    opt = Adam([still, moved], lr=0.1)
    for _ in range(5):
        still.grad, moved.grad = torch.zeros(4), torch.full((4,), 1e15)  # 1e15 squared is finite in float32
        opt.step()
    assert torch.equal(still, torch.ones(4))
    assert torch.isfinite(moved).all()
    assert torch.allclose(moved, torch.full((4,), 0.5), atol=1e-4)  # Adam's step is the rate for a constant gradient


@pytest.mark.parametrize(
    "kwargs, message",
    [({"eps": 0.0}, "eps must be > 0"), ({"betas": (0.9, 1.0)}, "betas in"), ({"weight_decay": 0.1}, None)],
)
def test_settings_that_would_divide_by_zero_are_refused(kwargs, message):
    p = torch.zeros(2, requires_grad=True)
    if message is None:
        Adam([p], **kwargs)  # an ordinary setting is taken
        return
    with pytest.raises(ValueError, match=message):
        Adam([p], **kwargs)


def test_a_group_setting_it_would_ignore_or_a_tensor_listed_twice_is_refused():
    p = torch.zeros(2, requires_grad=True)
    with pytest.raises(ValueError, match="'params' and 'lr' only"):
        Adam([{"params": [p], "eps": 1e-3}])
    with pytest.raises(ValueError, match="listed twice"):
        Adam([{"params": [p]}, {"params": [p], "lr": 0.1}])
