"""The footstep cost-map network and the GaitNet actor-critic (thesis 3.3.1, 3.4).

CostMapModel: four per-leg CostMapNets (weights not shared) mapping x_c (18) to four 5x5
cost maps; lower cost = better foothold, trained to [0, 1] targets.

GaitNetActorCritic: ranks K footstep candidates given x_g (25). Each candidate row is
[one-hot leg (4), dx, dy, cost] (7); no-action rows use a learned embedding instead of the
candidate encoder. The actor gives a logit and a swing duration per candidate; the critic
(same scorer architecture, separate weights, no duration head) turns all K logits into one
value. The action distribution is a categorical over candidates, with every no-action row
but the first at -inf, plus Normal(duration_mean(chosen), 0.01 s) for the chosen row.

Both modules keep their input normalisation as buffers so a checkpoint is self-contained.
Actions are stored as a (B, 2) float tensor [candidate index, swing duration (s)].
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import math
from typing import Any, NamedTuple

from gaitnet_common.constants import (
    COSTMAP_GRID,
    COSTMAP_PITCH,
    NUM_LEGS,
    SWING_DURATION_RANGE,
    XC_DIM,
    XG_DIM,
)
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

CANDIDATE_DIM = NUM_LEGS + 3  # one-hot leg (4), dx, dy, cost
COST_COLUMN = NUM_LEGS + 2  # index of the cost in a candidate row
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Build a dataclass config from a dict, rejecting unknown keys; tuples restored."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f'unknown {cls.__name__} keys: {unknown}')
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**values)


# ----------------------------------------------------------------------------- cost map


@dataclass(frozen=True)
class CostMapConfig:
    """Architecture of the per-leg footstep evaluation network (thesis Figure 3.6)."""

    input_dim: int = XC_DIM  # x_c size
    hidden: int = 64  # width of both FC layers; a square number, reshaped to 8x8
    conv_channels: int = 2  # output channels of the 3x3 convolution
    grid_size: int = COSTMAP_GRID  # the cost map is grid_size x grid_size per leg
    grid_pitch: float = COSTMAP_PITCH  # m between cost-map cells (metadata for post-processing)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CostMapConfig:
        return _config_from_dict(cls, data)


class CostMapNet(nn.Module):
    """One leg: FC 64 ReLU, FC 64 ReLU, reshape 8x8, Conv 1->2 3x3 ReLU, flatten, FC -> 5x5."""

    def __init__(self, cfg: CostMapConfig = CostMapConfig()) -> None:
        super().__init__()
        side = math.isqrt(cfg.hidden)
        if side * side != cfg.hidden:
            raise ValueError(f'hidden={cfg.hidden} must be a square number')
        self.side = side
        self.grid_size = cfg.grid_size
        self.fc1 = nn.Linear(cfg.input_dim, cfg.hidden)
        self.fc2 = nn.Linear(cfg.hidden, cfg.hidden)
        self.conv = nn.Conv2d(1, cfg.conv_channels, kernel_size=3, stride=1, padding=1)
        self.out = nn.Linear(cfg.conv_channels * cfg.hidden, cfg.grid_size * cfg.grid_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, input_dim), already normalised -> (B, grid_size, grid_size)."""
        h = F.relu(self.fc2(F.relu(self.fc1(x))))
        h = F.relu(self.conv(h.view(-1, 1, self.side, self.side)))
        return self.out(h.flatten(1)).view(-1, self.grid_size, self.grid_size)


class CostMapModel(nn.Module):
    """The four per-leg nets plus x_c normalisation: (B, 18) -> (B, 4, 5, 5)."""

    def __init__(self, cfg: CostMapConfig = CostMapConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        self.legs = nn.ModuleList(CostMapNet(cfg) for _ in range(NUM_LEGS))
        self.register_buffer('input_mean', torch.zeros(cfg.input_dim))
        self.register_buffer('input_std', torch.ones(cfg.input_dim))

    def set_normalization(self, mean: torch.Tensor, std: torch.Tensor,
                          min_std: float = 1e-6) -> None:
        """Store the training set's x_c mean and std (std floored at min_std)."""
        self.input_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.input_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(min_std))

    def forward(self, xc: torch.Tensor) -> torch.Tensor:
        x = (xc - self.input_mean) / self.input_std
        return torch.stack([net(x) for net in self.legs], dim=1)


# ----------------------------------------------------------------------------- GaitNet


@dataclass(frozen=True)
class GaitNetConfig:
    """Architecture, distribution and ablation settings of the GaitNet actor-critic."""

    state_dim: int = XG_DIM  # x_g size
    state_hidden: int = 128  # width of every state-encoder layer
    state_layers: int = 3  # state encoder depth (ReLU after each layer)
    candidate_hidden: int = 64  # width of every candidate-encoder layer
    candidate_layers: int = 2  # candidate encoder depth (ReLU after each layer)
    trunk_widths: tuple[int, ...] = (128, 64, 32)  # shared trunk, Linear+LayerNorm+ReLU each
    critic_hidden: tuple[int, ...] = (64, 64)  # value MLP over the K critic logits
    top_k: int = 8  # candidates per leg (thesis text 8, its code 16)
    num_noaction: int = 1  # trailing no-action rows beyond the 4 * top_k leg slots
    duration_min: float = SWING_DURATION_RANGE[0]  # s, lower end of the duration head's range
    duration_max: float = SWING_DURATION_RANGE[1]  # s, upper end of the duration head's range
    duration_std: float = 0.01  # s, fixed std of the duration normal
    duration_init: float = 0.24  # s, duration the untrained head starts at (thesis mean)
    offset_scale: float = 0.15  # m, dx and dy are divided by this (cost-map half span)
    ablate_cost: bool = False  # Cost-Ablated: the candidate cost input is zeroed
    fixed_duration: float | None = None  # Duration-Ablated: this swing time (s), head ignored

    @property
    def num_candidates(self) -> int:
        """K_total: rows of the candidate tensor."""
        return NUM_LEGS * self.top_k + self.num_noaction

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['trunk_widths'] = list(self.trunk_widths)
        d['critic_hidden'] = list(self.critic_hidden)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GaitNetConfig:
        return _config_from_dict(cls, data)


class GaitNetObs(NamedTuple):
    """One batch of policy inputs (torch, float32 except the mask)."""

    xg: torch.Tensor  # (B, 25) raw x_g
    candidates: torch.Tensor  # (B, K, 7) [one-hot leg, dx (m), dy (m), cost]
    noaction: torch.Tensor  # (B, K) bool, True on no-action rows


def _mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with a ReLU after every one (encoders)."""
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


class CandidateScorer(nn.Module):
    """Middle fusion: state encoder + candidate encoder -> trunk -> per-candidate heads."""

    def __init__(self, cfg: GaitNetConfig, with_duration: bool) -> None:
        super().__init__()
        self.state_encoder = _mlp([cfg.state_dim] + [cfg.state_hidden] * cfg.state_layers)
        self.candidate_encoder = _mlp(
            [CANDIDATE_DIM] + [cfg.candidate_hidden] * cfg.candidate_layers)
        self.noaction_embedding = nn.Parameter(torch.zeros(cfg.candidate_hidden))
        trunk: list[nn.Module] = []
        width = cfg.state_hidden + cfg.candidate_hidden
        for w in cfg.trunk_widths:
            trunk += [nn.Linear(width, w), nn.LayerNorm(w), nn.ReLU()]
            width = w
        self.trunk = nn.Sequential(*trunk)
        self.logit_head = nn.Linear(width, 1)
        # Near-uniform initial policy: small logit weights (common PPO practice).
        nn.init.normal_(self.logit_head.weight, std=0.01)
        nn.init.zeros_(self.logit_head.bias)
        nn.init.normal_(self.noaction_embedding, std=0.1)
        self.duration_head: nn.Linear | None = None
        if with_duration:
            self.duration_head = nn.Linear(width, 1)
            nn.init.normal_(self.duration_head.weight, std=0.01)
            frac = (cfg.duration_init - cfg.duration_min) / (cfg.duration_max - cfg.duration_min)
            nn.init.constant_(self.duration_head.bias, math.log(frac / (1.0 - frac)))

    def forward(self, xg: torch.Tensor, candidates: torch.Tensor,
                noaction: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Normalised inputs -> logits (B, K) and the duration head's sigmoid (B, K) or None."""
        state = self.state_encoder(xg)
        cand = self.candidate_encoder(candidates)
        cand = torch.where(noaction.unsqueeze(-1), self.noaction_embedding, cand)
        # The first trunk layer acts on concat(state, candidate): its state part is computed
        # once per row rather than once per candidate (the same sum, K times less work).
        first = self.trunk[0]
        width = state.shape[-1]
        h = (F.linear(cand, first.weight[:, width:])
             + F.linear(state, first.weight[:, :width], first.bias).unsqueeze(1))
        h = self.trunk[1:](h)
        logits = self.logit_head(h).squeeze(-1)
        if self.duration_head is None:
            return logits, None
        return logits, torch.sigmoid(self.duration_head(h).squeeze(-1))


def extra_noaction_mask(noaction: torch.Tensor) -> torch.Tensor:
    """True on the no-action rows that the distribution removes (all but the first)."""
    first = noaction & (torch.cumsum(noaction.to(torch.int32), dim=-1) == 1)
    return noaction & ~first


class FootstepDistribution:
    """Categorical over candidates, then Normal(duration_mean[chosen], std) for the duration.

    A no-action row executes no swing: no duration is sampled for it (its mean is returned)
    and its log-prob has no normal term; with a fixed duration there is no normal term at
    all. The normal's entropy is a constant (fixed std), so entropy() is the categorical
    entropy alone. Sampled durations are not clipped (the stored action must match its
    log-prob); footstep_from_choice clips what is executed to [duration_min, duration_max].
    """

    def __init__(self, logits: torch.Tensor, duration_mean: torch.Tensor,
                 noaction: torch.Tensor, duration_std: float,
                 fixed_duration: float | None) -> None:
        self.logits = logits.masked_fill(extra_noaction_mask(noaction), float('-inf'))
        self.log_probs = torch.log_softmax(self.logits, dim=-1)
        self.duration_mean = duration_mean
        self.noaction = noaction
        self.duration_std = duration_std
        self.fixed_duration = fixed_duration

    @property
    def probs(self) -> torch.Tensor:
        return self.log_probs.exp()

    def _mean_at(self, index: torch.Tensor) -> torch.Tensor:
        return self.duration_mean.gather(-1, index.unsqueeze(-1)).squeeze(-1)

    def _is_step(self, index: torch.Tensor) -> torch.Tensor:
        return ~self.noaction.gather(-1, index.unsqueeze(-1)).squeeze(-1)

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Sample a candidate, then its duration. Returns the (B, 2) action."""
        index = torch.multinomial(self.probs, 1, generator=generator).squeeze(-1)
        mean = self._mean_at(index)
        if self.fixed_duration is None:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype,
                                device=mean.device)
            duration = torch.where(self._is_step(index), mean + self.duration_std * noise, mean)
        else:
            duration = mean
        return torch.stack([index.to(mean.dtype), duration], dim=-1)

    def mode(self) -> torch.Tensor:
        """The argmax candidate with its mean duration: (B, 2)."""
        index = self.logits.argmax(dim=-1)
        mean = self._mean_at(index)
        return torch.stack([index.to(mean.dtype), mean], dim=-1)

    def log_prob(self, action: torch.Tensor) -> torch.Tensor:
        """(B,) categorical log-prob of the index + normal log-prob of the duration."""
        index = action[..., 0].long()
        lp = self.log_probs.gather(-1, index.unsqueeze(-1)).squeeze(-1)
        if self.fixed_duration is not None:
            return lp
        z = (action[..., 1] - self._mean_at(index)) / self.duration_std
        normal = -0.5 * z * z - math.log(self.duration_std) - _LOG_SQRT_2PI
        return lp + torch.where(self._is_step(index), normal, torch.zeros_like(normal))

    def entropy(self) -> torch.Tensor:
        """(B,) categorical entropy (masked rows contribute 0)."""
        # Zero the -inf log-probs first: 0 * -inf would make the value and gradient NaN.
        log_p = self.log_probs.masked_fill(torch.isneginf(self.log_probs), 0.0)
        return -(log_p.exp() * log_p).sum(-1)


class ActResult(NamedTuple):
    """What act() returns for a batch."""

    action: torch.Tensor  # (B, 2) [candidate index, duration s]
    log_prob: torch.Tensor  # (B,)
    value: torch.Tensor | None  # (B,), None when not requested
    logits: torch.Tensor  # (B, K) actor logits before masking
    duration_mean: torch.Tensor  # (B, K) s, per-candidate duration means


class GaitNetActorCritic(nn.Module):
    """GaitNet actor (logits + durations) and its critic, with x_g normalisation buffers."""

    def __init__(self, cfg: GaitNetConfig = GaitNetConfig()) -> None:
        super().__init__()
        if cfg.fixed_duration is not None and not (
                cfg.duration_min <= cfg.fixed_duration <= cfg.duration_max):
            raise ValueError(f'fixed_duration {cfg.fixed_duration} outside '
                             f'[{cfg.duration_min}, {cfg.duration_max}]')
        self.cfg = cfg
        self.actor = CandidateScorer(cfg, with_duration=True)
        self.critic = CandidateScorer(cfg, with_duration=False)
        sizes = [cfg.num_candidates, *cfg.critic_hidden]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(a, b), nn.ReLU()]
        layers.append(nn.Linear(sizes[-1], 1))
        self.value_mlp = nn.Sequential(*layers)
        self.register_buffer('xg_mean', torch.zeros(cfg.state_dim))
        self.register_buffer('xg_std', torch.ones(cfg.state_dim))
        # Per-column factor on candidate rows: dx, dy / offset_scale; cost x 0 when ablated.
        scale = torch.ones(CANDIDATE_DIM)
        scale[NUM_LEGS:NUM_LEGS + 2] = 1.0 / cfg.offset_scale
        if cfg.ablate_cost:
            scale[COST_COLUMN] = 0.0
        self.register_buffer('candidate_scale', scale, persistent=False)

    def set_normalization(self, mean: torch.Tensor, std: torch.Tensor,
                          min_std: float = 1e-6) -> None:
        """Store x_g mean and std (std floored at min_std)."""
        self.xg_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.xg_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(min_std))

    def _inputs(self, obs: GaitNetObs) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised x_g and scaled candidate rows (cost zeroed when ablated)."""
        xg = (obs.xg - self.xg_mean) / self.xg_std
        return xg, obs.candidates * self.candidate_scale

    def actor_outputs(self, obs: GaitNetObs) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw actor logits (B, K) and per-candidate duration means (B, K) in s."""
        xg, cand = self._inputs(obs)
        logits, frac = self.actor(xg, cand, obs.noaction)
        if self.cfg.fixed_duration is not None:
            duration = torch.full_like(logits, self.cfg.fixed_duration)
        else:
            span = self.cfg.duration_max - self.cfg.duration_min
            duration = self.cfg.duration_min + span * frac
        return logits, duration

    def distribution(self, obs: GaitNetObs) -> FootstepDistribution:
        logits, duration = self.actor_outputs(obs)
        return self.make_distribution(logits, duration, obs.noaction)

    def make_distribution(self, logits: torch.Tensor, duration: torch.Tensor,
                      noaction: torch.Tensor) -> FootstepDistribution:
        return FootstepDistribution(logits, duration, noaction, self.cfg.duration_std,
                                    self.cfg.fixed_duration)

    def value(self, obs: GaitNetObs) -> torch.Tensor:
        """(B,) critic value from all K critic logits."""
        if obs.candidates.shape[1] != self.cfg.num_candidates:
            raise ValueError(f'critic expects {self.cfg.num_candidates} candidates, got '
                             f'{obs.candidates.shape[1]}')
        xg, cand = self._inputs(obs)
        logits, _ = self.critic(xg, cand, obs.noaction)
        return self.value_mlp(logits).squeeze(-1)

    def act(self, obs: GaitNetObs, deterministic: bool = False, with_value: bool = True,
            generator: torch.Generator | None = None) -> ActResult:
        """Choose an action per batch row: argmax + mean duration, or a sample."""
        logits, duration = self.actor_outputs(obs)
        dist = self.make_distribution(logits, duration, obs.noaction)
        action = dist.mode() if deterministic else dist.sample(generator)
        value = self.value(obs) if with_value else None
        return ActResult(action, dist.log_prob(action), value, logits, duration)

    def evaluate(self, obs: GaitNetObs, action: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """PPO update: (log_prob (B,), entropy (B,), value (B,)) of stored actions."""
        dist = self.distribution(obs)
        return dist.log_prob(action), dist.entropy(), self.value(obs)


# ----------------------------------------------------------------------------- inference
# numpy snapshots of trained modules for the 25 Hz planner: the same numbers as the torch
# forward passes (parity-tested) without torch's per-op dispatch cost on tiny batches.
# A snapshot copies the weights when it is made; re-make it after further training.


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float32)


class CostMapInference:
    """numpy CostMapModel.forward: (B, 18) or (18,) -> (B, 4, 5, 5) or (4, 5, 5)."""

    def __init__(self, model: CostMapModel) -> None:
        nets = list(model.legs)
        g = model.cfg.grid_size
        self.grid_size = g
        self.mean, self.std = _np(model.input_mean), _np(model.input_std)
        self.w1 = np.stack([_np(n.fc1.weight).T for n in nets])  # (4, 18, 64)
        self.b1 = np.stack([_np(n.fc1.bias) for n in nets])[:, None, :]
        self.w2 = np.stack([_np(n.fc2.weight).T for n in nets])
        self.b2 = np.stack([_np(n.fc2.bias) for n in nets])[:, None, :]
        # The 3x3 convolution is linear in its 8x8 input: its (64, C*64) matrix, found by
        # convolving the 64 unit images; flattening is channel-major as in CostMapNet.
        side = nets[0].side
        basis = torch.eye(side * side).view(-1, 1, side, side)
        with torch.no_grad():
            self.wc = np.stack([
                _np(F.conv2d(basis, n.conv.weight, None, padding=1).flatten(1)) for n in nets])
        self.bc = np.stack([_np(n.conv.bias.repeat_interleave(side * side)) for n in nets])
        self.bc = self.bc[:, None, :]
        self.wo = np.stack([_np(n.out.weight).T for n in nets])
        self.bo = np.stack([_np(n.out.bias) for n in nets])[:, None, :]

    def __call__(self, xc: np.ndarray) -> np.ndarray:
        x = np.asarray(xc, dtype=np.float32)
        single = x.ndim == 1
        x = ((x.reshape(-1, x.shape[-1]) - self.mean) / self.std)[None]  # (1, B, 18)
        h = np.maximum(x @ self.w1 + self.b1, 0.0)
        h = np.maximum(h @ self.w2 + self.b2, 0.0)
        h = np.maximum(h @ self.wc + self.bc, 0.0)
        out = (h @ self.wo + self.bo).transpose(1, 0, 2)  # (B, 4, g*g)
        out = out.reshape(-1, NUM_LEGS, self.grid_size, self.grid_size)
        return out[0] if single else out


class GaitNetActorInference:
    """numpy GaitNet actor: per-candidate logits and duration means, and the action choice.

    Sampling draws from the same distribution as FootstepDistribution with a numpy
    Generator (not torch's stream).
    """

    def __init__(self, model: GaitNetActorCritic) -> None:
        cfg = model.cfg
        self.cfg = cfg
        actor = model.actor
        self.xg_mean, self.xg_std = _np(model.xg_mean), _np(model.xg_std)
        self.scale = _np(model.candidate_scale)
        self.state = [(_np(m.weight).T, _np(m.bias)) for m in actor.state_encoder
                      if isinstance(m, nn.Linear)]
        self.cand = [(_np(m.weight).T, _np(m.bias)) for m in actor.candidate_encoder
                     if isinstance(m, nn.Linear)]
        self.noaction_embedding = _np(actor.noaction_embedding)
        mods = list(actor.trunk)
        self.trunk = [(_np(lin.weight).T, _np(lin.bias), _np(ln.weight), _np(ln.bias), ln.eps)
                      for lin, ln in zip(mods[0::3], mods[1::3])]
        # The first trunk layer acts on concat(state, candidate): split its weight so the
        # state part is computed once per robot rather than once per candidate.
        self.first_state_w = self.trunk[0][0][:cfg.state_hidden]
        self.first_cand_w = self.trunk[0][0][cfg.state_hidden:]
        assert actor.duration_head is not None
        self.head_w = np.concatenate([_np(actor.logit_head.weight),
                                      _np(actor.duration_head.weight)]).T  # (W, 2)
        self.head_b = np.concatenate([_np(actor.logit_head.bias),
                                      _np(actor.duration_head.bias)])

    def outputs(self, xg: np.ndarray, candidates: np.ndarray,
                noaction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """xg (B, 25), candidates (B, K, 7), noaction (B, K) -> logits, durations (B, K)."""
        s = (np.asarray(xg, dtype=np.float32) - self.xg_mean) / self.xg_std
        for w, b in self.state:
            s = np.maximum(s @ w + b, 0.0)
        c = np.asarray(candidates, dtype=np.float32) * self.scale
        for w, b in self.cand:
            c = np.maximum(c @ w + b, 0.0)
        c[noaction] = self.noaction_embedding
        z = c
        for i, (w, b, gamma, beta, eps) in enumerate(self.trunk):
            if i == 0:
                z = z @ self.first_cand_w + (s @ self.first_state_w + b)[:, None, :]
            else:
                z = z @ w + b
            z -= z.mean(axis=-1, keepdims=True)
            scale = gamma / np.sqrt(np.square(z).mean(axis=-1, keepdims=True) + eps)
            z *= scale
            z += beta
            np.maximum(z, 0.0, out=z)
        out = z @ self.head_w + self.head_b
        logits = out[..., 0]
        if self.cfg.fixed_duration is not None:
            durations = np.full_like(logits, self.cfg.fixed_duration)
        else:
            span = self.cfg.duration_max - self.cfg.duration_min
            durations = self.cfg.duration_min + span / (1.0 + np.exp(-out[..., 1]))
        return logits, durations.astype(np.float32)

    @staticmethod
    def masked_logits(logits: np.ndarray, noaction: np.ndarray) -> np.ndarray:
        """All no-action rows but the first of each batch row set to -inf."""
        extra = noaction & (np.cumsum(noaction, axis=-1) > 1)
        return np.where(extra, -np.inf, logits)

    def choose(self, logits: np.ndarray, durations: np.ndarray, noaction: np.ndarray,
               rng: np.random.Generator | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(index, duration, categorical probability) per batch row.

        rng None: argmax + mean duration. Otherwise a candidate is sampled, then its
        duration from Normal(mean, duration_std) (footsteps only, not with a fixed duration).
        """
        masked = self.masked_logits(logits, noaction)
        z = masked - masked.max(axis=-1, keepdims=True)
        p = np.exp(z)
        p /= p.sum(axis=-1, keepdims=True)
        rows = np.arange(logits.shape[0])
        if rng is None:
            index = masked.argmax(axis=-1)
            duration = durations[rows, index]
        else:
            u = rng.random(logits.shape[0])[:, None]
            index = np.minimum((np.cumsum(p, axis=-1) < u).sum(axis=-1), logits.shape[1] - 1)
            index = np.where(p[rows, index] > 0, index, masked.argmax(axis=-1))
            duration = durations[rows, index].copy()
            if self.cfg.fixed_duration is None:
                step = ~noaction[rows, index]
                noise = rng.standard_normal(logits.shape[0]).astype(np.float32)
                duration[step] += self.cfg.duration_std * noise[step]
        return index, duration, p[rows, index]
