"""The paper's networks: the nine-layer IL CNN (five convolutions and four fully connected
layers, the shape of NVIDIA's PilotNet adapted to 64x64 input, three heads), its split into a
perception network and an action network, and the DDPG critic.

    ILNet(x) == ActionNet(PerceptionNet(x))            (exactly: the same modules)

- `PerceptionNet`: conv 5x5/2 (24), 5x5/2 (36), 5x5/2 (48), 3x3/1 (64, pad 1), 3x3/1 (64, pad 1)
  -> flatten (64 x 5 x 5) -> FC 1600-100 -> FC 100-`feature_dim` (50): the feature vector.
  Input: raw uint8 images (N, 3, H, W); normalised inside (x / 255 - 0.5), so a checkpoint
  works on what the environment returns.
- `ActionNet`: FC `feature_dim`-10 -> heads: steer (tanh), throttle (sigmoid), brake (sigmoid).
- Optionally (`NetConfig.affordances` > 0) a linear affordance head on the features, trained
  beside the action heads to predict scaled true-state quantities (`dirl.learn.data.AFFORDANCES`), so
  that the features hold what a reward such as eq7 needs; the policy does not use it.
- `Critic`: Q(features, action) -> one value (a single Q-value is the correct DDPG critic; the
  paper's "values of three actions" would be a different algorithm).
- `Ensemble`: K modules of one structure as one batched computation (AMDDPG's sub-policies).
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class NetConfig:
    """Shapes of the IL network."""

    image_size: tuple[int, int] = (64, 64)
    feature_dim: int = 50
    fc1: int = 100
    fc3: int = 10
    affordances: int = 0
    """Outputs of the affordance head (0: no head)."""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["image_size"] = list(self.image_size)
        return d

    @staticmethod
    def from_dict(d: dict) -> "NetConfig":
        d = dict(d)
        d["image_size"] = tuple(d["image_size"])
        return NetConfig(**d)


def _conv_out(n: int, k: int, s: int, p: int = 0) -> int:
    return (n + 2 * p - k) // s + 1


class _ELUFunction(torch.autograd.Function):
    """ELU (alpha 1): max(exp(min(x, 0)) - 1, x), the backward PyTorch's own (from the output)."""

    generate_vmap_rule = True

    @staticmethod
    def forward(x: torch.Tensor) -> torch.Tensor:
        return torch.maximum(x.clamp_max(0).exp_().sub_(1), x)

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(output)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.elu_backward(grad, 1.0, 1.0, 1.0, True, y)


class ELU(nn.Module):
    """`nn.ELU()`'s function (alpha 1) for the perception network, 3-4x faster on the CPU: PyTorch's
    CPU kernel evaluates expm1, which measured 8x slower than its exp (PyTorch 2.16, AVX-512,
    an AMD EPYC). Here ELU(x) = max(exp(min(x, 0)) - 1, x), within 6e-8 of nn.ELU (x >= 0: x
    exactly; x < 0: exp(x) - 1, which is above x). On a GPU it is nn.ELU's kernel. The IL net's
    forward pass of 16-32 images is 1.3-1.5x faster with it, a gradient step 1.2-1.3x, one
    policy's evaluation 1.4x (`benches/python/bench_nets.py`, docs/benchmarks.md)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.device.type != "cpu":
            return nn.functional.elu(x)
        if x.requires_grad and torch.is_grad_enabled():
            return _ELUFunction.apply(x)
        return _ELUFunction.forward(x)  # no graph to record: without the Function's call overhead


class PerceptionNet(nn.Module):
    """Five convolutions and the first two fully connected layers of the IL net."""

    def __init__(self, cfg: NetConfig = NetConfig()):
        super().__init__()
        self.cfg = cfg
        self.convs = nn.Sequential(
            nn.Conv2d(3, 24, 5, stride=2), ELU(),
            nn.Conv2d(24, 36, 5, stride=2), ELU(),
            nn.Conv2d(36, 48, 5, stride=2), ELU(),
            nn.Conv2d(48, 64, 3, stride=1, padding=1), ELU(),
            nn.Conv2d(64, 64, 3, stride=1, padding=1), ELU(),
        )
        h, w = cfg.image_size
        for k, s in ((5, 2), (5, 2), (5, 2)):
            h, w = _conv_out(h, k, s), _conv_out(w, k, s)
        if h < 1 or w < 1:
            raise ValueError(f"image_size {cfg.image_size} is too small for the network")
        self.fc = nn.Sequential(
            nn.Flatten(),
            nn.Linear(64 * h * w, cfg.fc1), ELU(),
            nn.Linear(cfg.fc1, cfg.feature_dim), ELU(),
        )

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be (N, 3, H, W), got {tuple(images.shape)}")
        # Channels-last input: oneDNN's convolutions on the CPU run 1.3-1.6x faster on it
        # (measured: batch 32, forward and backward); the results are the same. The layout is
        # changed on the uint8 images (a quarter of the bytes); the float ops keep it.
        x = images.contiguous(memory_format=torch.channels_last).float() / 255.0 - 0.5
        return self.fc(self.convs(x))


class ActionNet(nn.Module):
    """The last fully connected layer and the three heads; the DDPG actor's structure."""

    def __init__(self, cfg: NetConfig = NetConfig()):
        super().__init__()
        self.cfg = cfg
        self.fc3 = nn.Sequential(nn.Linear(cfg.feature_dim, cfg.fc3), nn.ELU())
        self.heads = nn.Linear(cfg.fc3, 3)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        z = self.heads(self.fc3(features))
        return torch.cat([torch.tanh(z[:, :1]), torch.sigmoid(z[:, 1:])], dim=1)


class ILNet(nn.Module):
    """The nine-layer IL network: `action(perception(images))`."""

    def __init__(self, cfg: NetConfig = NetConfig()):
        super().__init__()
        self.cfg = cfg
        self.perception = PerceptionNet(cfg)
        self.action = ActionNet(cfg)
        self.affordance = nn.Linear(cfg.feature_dim, cfg.affordances) if cfg.affordances else None

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.action(self.perception(images))


class Critic(nn.Module):
    """Q(features, action): two hidden layers of `hidden` units."""

    def __init__(self, feature_dim: int, action_dim: int = 3, hidden: int = 256):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(feature_dim + action_dim, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, 1),
        )

    def forward(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([features, actions], dim=1)).squeeze(1)


class Ensemble(nn.Module):
    """K modules of one structure run as one computation on inputs with a leading K axis. With
    K > 1 their parameters are stacked (K, ...) and the members run under `torch.vmap` of
    `functional_call` (AMDDPG's K actors or critics update in one step of one optimiser). With
    K = 1 it holds the module itself and calls it, so it computes exactly what that module does."""

    def __init__(self, modules: list[nn.Module]):
        super().__init__()
        self.k = len(modules)
        if self.k == 1:
            self.one = modules[0]
            return
        params, _ = torch.func.stack_module_state(modules)
        self._names = list(params)
        self.stacked = nn.ParameterList([nn.Parameter(p.detach().clone()) for p in params.values()])
        self._base = [copy.deepcopy(modules[0]).to("meta")]  # a list: not a submodule, no state

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        if self.k == 1:
            return self.one(*(x[0] for x in xs)).unsqueeze(0)
        base = self._base[0]
        params = dict(zip(self._names, self.stacked, strict=True))
        return torch.vmap(lambda p, *a: torch.func.functional_call(base, p, a))(params, *xs)

    def member(self, k: int, like: nn.Module) -> nn.Module:
        """A copy of `like` (a module of the members' structure) with member k's parameters."""
        if self.k == 1:
            return copy.deepcopy(self.one)
        out = copy.deepcopy(like)
        out.load_state_dict({n: p[k].detach().clone() for n, p in zip(self._names, self.stacked, strict=True)})
        return out


def flush_denormals() -> None:
    """Turns on flush-to-zero for this process. As DDPG from pixels trains, some values in its
    backward pass become denormal, which x86 handles in microcode: one update became 2.5x
    slower (65 ms against 26 ms with 2 threads, on a 10,000-step checkpoint). The flag lives in
    each thread's MXCSR register and threads started later inherit it, so call this first thing
    in a training process, before PyTorch starts its thread pool (a pool started earlier keeps
    denormals on its workers). dirl's commands do; importing dirl does not, because the flag is
    global processor state that other code may not expect (hypothesis refuses to run under it)."""
    torch.set_flush_denormal(True)


def pick_device(name: str = "auto") -> torch.device:
    """`auto`: CUDA when present, else the CPU; or any torch device name."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError as e:
        raise ValueError(f"unknown device {name!r}: {e}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' requested but CUDA is not available")
    return dev
