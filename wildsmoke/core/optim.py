"""Adam for the stages that fit: the arithmetic of ``torch.optim.Adam`` / ``AdamW``, without torch's compiler.

``torch.optim``'s ``step`` imports ``torch._dynamo`` on its first call (to mark graph breaks for
``torch.compile``, which this project never uses): 1.3-1.8 s of start-up in every stage that fits
something (masks, dehaze, physical, visual, the view prior) on the 2-core machines. :class:`Adam` does the update
of torch's one-tensor-at-a-time path (the one it takes on the CPU) operation for operation, so a
fit gives the same bits as with ``torch.optim.Adam`` on the CPU (tests/test_optim.py); on CUDA torch
would batch the tensors, this class does not.
"""

from collections.abc import Iterable

import torch

# torch.optim.Adam's defaults
BETAS = (0.9, 0.999)
EPS = 1e-8


class Adam:
    """Adam over groups of tensors: ``params`` an iterable of tensors, or of ``{"params": [...], "lr": float}``
    groups (a group without ``lr`` takes ``lr``).

    ``weight_decay`` adds ``weight_decay * param`` to the gradient (Adam's L2), or with ``decoupled``
    shrinks the parameter by ``lr * weight_decay`` first (AdamW). ``lr_factor`` scales every group's
    rate (a schedule sets it before each step, as ``LambdaLR`` sets ``base_lr * factor``). A tensor
    without a gradient at a step is left as it is, its moments not advanced.
    """

    def __init__(
        self,
        params: Iterable,
        lr: float = 1e-3,
        betas: tuple[float, float] = BETAS,
        eps: float = EPS,
        weight_decay: float = 0.0,
        decoupled: bool = False,
    ):
        if not eps > 0 or not all(0 <= b < 1 for b in betas):
            raise ValueError(f"Adam: eps must be > 0 and betas in [0, 1) (they divide), got eps {eps}, betas {betas}")
        items = list(params)
        groups = items if items and isinstance(items[0], dict) else [{"params": items}]
        if any(set(g) - {"params", "lr"} for g in groups):
            raise ValueError(f"Adam: a group takes 'params' and 'lr' only, got {[sorted(g) for g in groups]}")
        self.groups = [{"params": list(g["params"]), "lr": float(g.get("lr", lr))} for g in groups]
        every = [id(p) for g in self.groups for p in g["params"]]
        if len(set(every)) != len(every):
            raise ValueError("Adam: a tensor is listed twice")
        self.betas, self.eps, self.weight_decay, self.decoupled = betas, eps, weight_decay, decoupled
        self.lr_factor = 1.0
        self.state: dict[torch.Tensor, dict] = {}  # per tensor: "step" (int), "exp_avg", "exp_avg_sq"

    def zero_grad(self) -> None:
        """Drop every tensor's gradient (``set_to_none``, torch's default)."""
        for group in self.groups:
            for p in group["params"]:
                p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One update of every tensor that has a gradient, in place."""
        beta1, beta2 = self.betas
        for group in self.groups:
            lr = group["lr"] * self.lr_factor
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state.get(p)
                if state is None:
                    state = self.state[p] = {
                        "step": 0,
                        "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                        "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                    }
                grad = p.grad
                state["step"] += 1
                if self.weight_decay != 0:
                    if self.decoupled:
                        p.mul_(1 - lr * self.weight_decay)
                    else:
                        grad = grad.add(p, alpha=self.weight_decay)
                exp_avg, exp_avg_sq = state["exp_avg"], state["exp_avg_sq"]
                exp_avg.lerp_(grad, 1 - beta1)
                exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
                step = float(state["step"])
                bias_correction1 = 1 - beta1**step  # > 0 for beta1 < 1 and step >= 1
                bias_correction2_sqrt = (1 - beta2**step) ** 0.5
                denom = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(self.eps)  # eps > 0 guards the division below
                p.addcdiv_(exp_avg, denom, value=-(lr / bias_correction1))

    def copy_to(self, params: list[torch.Tensor]) -> "Adam":
        """An optimiser over ``params`` (one for each of this one's tensors, in order) that starts
        from a copy of this one's rates, factor and moments: the two then step independently."""
        mine = [p for group in self.groups for p in group["params"]]
        if len(params) != len(mine):
            raise ValueError(f"Adam.copy_to: {len(params)} tensors for an optimiser over {len(mine)}")
        twin = dict(zip(mine, params))
        new = Adam(
            [{"params": [twin[p] for p in g["params"]], "lr": g["lr"]} for g in self.groups],
            betas=self.betas,
            eps=self.eps,
            weight_decay=self.weight_decay,
            decoupled=self.decoupled,
        )
        new.lr_factor = self.lr_factor
        for p, state in self.state.items():
            new.state[twin[p]] = {
                "step": state["step"],
                "exp_avg": state["exp_avg"].clone(),
                "exp_avg_sq": state["exp_avg_sq"].clone(),
            }
        return new
