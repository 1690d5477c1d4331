"""PPO for the GaitNet actor-critic: rollout storage, GAE with time-out bootstrapping, update.

Hyperparameters are the thesis' Table A.3 (rsl_rl's PPO names): clip 0.3, 8 epochs,
4 mini-batches, value loss coefficient 0.5, entropy coefficient 0.02, lr 3e-4, max grad
norm 1.0, clipped value loss, gamma 0.99, lambda 0.95.

Time-outs (time_out, terrain_out_of_bounds) end an episode without a failure: the return is
bootstrapped with gamma * V(terminal observation), i.e. that amount is added to the reward
of the step, and the trace is cut there like for a failure (the next row is a new episode).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from gaitnet_planner.networks import FootstepDistribution, GaitNetActorCritic, GaitNetObs
import torch
from torch import nn


@dataclass
class PPOConfig:
    """PPO hyperparameters (thesis Table A.3)."""

    clip_param: float = 0.3  # policy ratio clip (and value clip)
    num_learning_epochs: int = 8  # passes over each rollout
    num_mini_batches: int = 4  # mini-batches per pass
    value_loss_coef: float = 0.5  # weight of the value loss
    entropy_coef: float = 0.02  # weight of the entropy bonus
    learning_rate: float = 3e-4  # Adam step size
    max_grad_norm: float = 1.0  # global gradient norm clip
    use_clipped_value_loss: bool = True  # PPO2-style clipped value loss
    gamma: float = 0.99  # discount per decision (25 Hz)
    lam: float = 0.95  # GAE lambda
    normalize_advantages: bool = True  # standardise advantages over the rollout
    # > 0: rsl_rl's adaptive schedule (not in Table A.3): after each mini-batch the step
    # size is divided by 1.5 when its approx. KL exceeds 2 x desired_kl and multiplied by
    # 1.5 below desired_kl / 2, within [lr_min, lr_max]. 0: the fixed learning_rate.
    desired_kl: float = 0.0
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    # Weight of KL(reference || policy) in the loss when PPO is given a reference policy
    # (fine-tuning a warm start; not in the thesis, which trains from scratch).
    anchor_coef: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def compute_gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor,
                last_values: torch.Tensor, gamma: float, lam: float,
                bootstrap: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns (T, N) by GAE.

    rewards, values, dones (T, N): dones[t] is True when step t ended its episode (a failure
    or a time-out). last_values (N,): V of the observation after the last step.
    bootstrap (T, N): V(terminal observation) where step t was a time-out, else 0; it is
    added to the reward as gamma * bootstrap.
    """
    steps = rewards.shape[0]
    rewards = rewards.to(torch.float64)
    if bootstrap is not None:
        rewards = rewards + gamma * bootstrap.to(torch.float64)
    values64 = values.to(torch.float64)
    not_done = 1.0 - dones.to(torch.float64)
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(rewards[0])
    next_value = last_values.to(torch.float64)
    for t in reversed(range(steps)):
        delta = rewards[t] + gamma * next_value * not_done[t] - values64[t]
        last = delta + gamma * lam * not_done[t] * last
        adv[t] = last
        next_value = values64[t]
    returns = adv + values64
    return adv.to(values.dtype), returns.to(values.dtype)


class RolloutStorage:
    """T steps x N robots of observations, actions and PPO statistics."""

    def __init__(self, steps: int, num_envs: int, num_candidates: int, xg_dim: int,
                 cand_dim: int) -> None:
        t, n, k = steps, num_envs, num_candidates
        self.steps, self.num_envs = steps, num_envs
        self.xg = torch.zeros(t, n, xg_dim)
        self.candidates = torch.zeros(t, n, k, cand_dim)
        self.noaction = torch.zeros(t, n, k, dtype=torch.bool)
        self.actions = torch.zeros(t, n, 2)
        self.log_probs = torch.zeros(t, n)
        self.values = torch.zeros(t, n)
        self.rewards = torch.zeros(t, n)
        self.dones = torch.zeros(t, n, dtype=torch.bool)
        self.bootstrap = torch.zeros(t, n)
        self.advantages = torch.zeros(t, n)
        self.returns = torch.zeros(t, n)
        self.step = 0

    def add(self, obs: GaitNetObs, action: torch.Tensor, log_prob: torch.Tensor,
            value: torch.Tensor, reward: torch.Tensor, done: torch.Tensor,
            bootstrap: torch.Tensor) -> None:
        if self.step >= self.steps:
            raise RuntimeError('rollout storage is full')
        i = self.step
        self.xg[i] = obs.xg
        self.candidates[i] = obs.candidates
        self.noaction[i] = obs.noaction
        self.actions[i] = action
        self.log_probs[i] = log_prob
        self.values[i] = value
        self.rewards[i] = reward
        self.dones[i] = done
        self.bootstrap[i] = bootstrap
        self.step += 1

    def compute_returns(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        self.advantages, self.returns = compute_gae(self.rewards, self.values, self.dones,
                                                    last_values, gamma, lam, self.bootstrap)

    def clear(self) -> None:
        self.step = 0

    def flat(self) -> dict[str, torch.Tensor]:
        """Every field flattened to (T * N, ...)."""
        n = self.steps * self.num_envs
        return {
            'xg': self.xg.reshape(n, -1), 'candidates': self.candidates.reshape(
                n, *self.candidates.shape[2:]), 'noaction': self.noaction.reshape(n, -1),
            'actions': self.actions.reshape(n, 2), 'log_probs': self.log_probs.reshape(n),
            'values': self.values.reshape(n), 'advantages': self.advantages.reshape(n),
            'returns': self.returns.reshape(n)}


@dataclass
class LossTerms:
    """One mini-batch's PPO loss and its parts."""

    loss: torch.Tensor  # total, to backpropagate
    surrogate: torch.Tensor  # clipped policy objective as a loss (-min(...)).mean()
    unclipped_surrogate: torch.Tensor  # -(ratio * A).mean()
    value: torch.Tensor  # value loss (clipped if configured)
    entropy: torch.Tensor  # mean entropy
    approx_kl: torch.Tensor  # mean of (ratio - 1) - log ratio
    clip_fraction: torch.Tensor  # share of samples with |ratio - 1| > clip
    anchor_kl: torch.Tensor  # mean KL(reference || policy), 0 without a reference


def footstep_kl(ref: FootstepDistribution, new: FootstepDistribution) -> torch.Tensor:
    """(B,) KL(ref || new) of the joint (candidate, duration) distribution, exactly.

    The duration is a normal of the same fixed std given the candidate, so
    KL = KL(categorical) + sum_k p_ref(k) (mu_ref_k - mu_k)^2 / (2 std^2) over footstep rows
    (no-action rows have no duration; with a fixed duration the second term is 0).
    """
    masked = torch.isneginf(ref.log_probs)  # the same rows are masked in both (same obs)
    lp_ref = ref.log_probs.masked_fill(masked, 0.0)
    lp_new = new.log_probs.masked_fill(masked, 0.0)
    p_ref = lp_ref.exp().masked_fill(masked, 0.0)
    kl = (p_ref * (lp_ref - lp_new)).sum(-1)
    if new.fixed_duration is None:
        gap = (ref.duration_mean - new.duration_mean).pow(2) / (2.0 * new.duration_std ** 2)
        kl = kl + (p_ref * gap.masked_fill(new.noaction, 0.0)).sum(-1)
    return kl


def ppo_loss(model: GaitNetActorCritic, batch: dict[str, torch.Tensor],
             cfg: PPOConfig, value_only: bool = False,
             reference: GaitNetActorCritic | None = None) -> LossTerms:
    """PPO loss of a mini-batch (fields as RolloutStorage.flat, advantages normalised).

    value_only: the loss is the value term alone (critic warm-up); the policy terms are
    still reported but get no gradient, so the actor is left as it is.
    reference: a frozen policy (the warm start); cfg.anchor_coef x KL(reference || policy)
    on the mini-batch's observations is added to the loss (a behaviour-cloning anchor).
    """
    obs = GaitNetObs(batch['xg'], batch['candidates'], batch['noaction'])
    dist = model.distribution(obs)
    log_prob, entropy, value = dist.log_prob(batch['actions']), dist.entropy(), model.value(obs)
    log_ratio = log_prob - batch['log_probs']
    ratio = torch.exp(log_ratio)
    adv = batch['advantages']
    surr1 = ratio * adv
    surr2 = torch.clamp(ratio, 1.0 - cfg.clip_param, 1.0 + cfg.clip_param) * adv
    surrogate = -torch.min(surr1, surr2).mean()
    ret = batch['returns']
    if cfg.use_clipped_value_loss:
        old_v = batch['values']
        v_clipped = old_v + (value - old_v).clamp(-cfg.clip_param, cfg.clip_param)
        value_loss = torch.max((value - ret).pow(2), (v_clipped - ret).pow(2)).mean()
    else:
        value_loss = (value - ret).pow(2).mean()
    ent = entropy.mean()
    anchor = torch.zeros(())
    if reference is not None:
        with torch.no_grad():
            ref = reference.distribution(obs)
        anchor = footstep_kl(ref, dist).mean()
    if value_only:
        loss = cfg.value_loss_coef * value_loss
        surrogate, ent, anchor = surrogate.detach(), ent.detach(), anchor.detach()
    else:
        loss = (surrogate + cfg.value_loss_coef * value_loss - cfg.entropy_coef * ent
                + cfg.anchor_coef * anchor)
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()
        clip_fraction = ((ratio - 1.0).abs() > cfg.clip_param).float().mean()
    return LossTerms(loss, surrogate, -surr1.mean(), value_loss, ent, approx_kl, clip_fraction,
                     anchor)


class PPO:
    """The update: epochs x shuffled mini-batches of the rollout, Adam, grad clipping."""

    def __init__(self, model: GaitNetActorCritic, cfg: PPOConfig,
                 generator: torch.Generator | None = None,
                 reference: GaitNetActorCritic | None = None) -> None:
        self.model = model
        self.reference = reference.eval().requires_grad_(False) if reference else None
        self.cfg = cfg
        self.optimizer = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
        self.generator = generator

    def update(self, storage: RolloutStorage, value_only: bool = False) -> dict[str, float]:
        """Run the PPO epochs on a filled storage (returns computed); mean statistics.

        value_only: train the critic alone (warm-up of a critic on a pretrained actor);
        the actor's parameters get no gradient, so Adam leaves them (and their moments)
        untouched.
        """
        cfg = self.cfg
        data = storage.flat()
        if cfg.normalize_advantages:
            adv = data['advantages']
            data['advantages'] = (adv - adv.mean()) / (adv.std() + 1e-8)
        n = data['values'].shape[0]
        mb = max(1, n // cfg.num_mini_batches)
        sums: dict[str, float] = {}
        count = 0
        self.model.train()
        for _ in range(cfg.num_learning_epochs):
            perm = torch.randperm(n, generator=self.generator)
            for j in range(cfg.num_mini_batches):
                idx = perm[j * mb:(j + 1) * mb] if j < cfg.num_mini_batches - 1 \
                    else perm[j * mb:]
                if idx.numel() == 0:
                    continue
                terms = ppo_loss(self.model, {k: v[idx] for k, v in data.items()}, cfg,
                                 value_only, self.reference)
                self.optimizer.zero_grad()
                terms.loss.backward()
                grad_norm = nn.utils.clip_grad_norm_(self.model.parameters(),
                                                     cfg.max_grad_norm)
                self.optimizer.step()
                if cfg.desired_kl > 0.0 and not value_only:
                    self._adapt_lr(float(terms.approx_kl))
                for k in ('loss', 'surrogate', 'value', 'entropy', 'approx_kl',
                          'clip_fraction', 'anchor_kl'):
                    sums[k] = sums.get(k, 0.0) + float(getattr(terms, k).detach())
                sums['grad_norm'] = sums.get('grad_norm', 0.0) + float(grad_norm)
                count += 1
        self.model.eval()
        out = {k: v / max(count, 1) for k, v in sums.items()}
        out['learning_rate'] = self.learning_rate
        return out

    @property
    def learning_rate(self) -> float:
        return float(self.optimizer.param_groups[0]['lr'])

    def _adapt_lr(self, kl: float) -> None:
        """rsl_rl's adaptive rule on one mini-batch's approximate KL."""
        cfg, lr = self.cfg, self.learning_rate
        if kl > 2.0 * cfg.desired_kl:
            lr = max(cfg.lr_min, lr / 1.5)
        elif kl < 0.5 * cfg.desired_kl:
            lr = min(cfg.lr_max, lr * 1.5)
        for group in self.optimizer.param_groups:
            group['lr'] = lr


__all__ = ['LossTerms', 'PPO', 'PPOConfig', 'RolloutStorage', 'compute_gae', 'footstep_kl',
           'ppo_loss']
