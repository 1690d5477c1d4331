"""Train GaitNet with PPO in the in-process vectorised environment (thesis 3.4.2, App. A).

    python training/train_ppo.py --smoke --out /tmp/ppo_smoke           # < 1 min end to end
    python training/train_ppo.py --num-envs 8 --steps-per-env 64 --out runs/gaitnet
    python training/train_ppo.py --out runs/gaitnet --resume            # continue a run
    python training/train_ppo.py --out runs/gaitnet --resume --iterations 0 \\
        --export ros2_ws/src/gaitnet_planner/models/gaitnet.pt           # export only
    python training/train_ppo.py --ablate-cost --out runs/gaitnet_cost_ablated
    python training/train_ppo.py --fixed-duration 0.247 --out runs/gaitnet_duration_ablated

One iteration = a rollout of --steps-per-env decisions from each of --num-envs robots
(thesis: 100 robots x 500 decisions = 20 s each), then the PPO update (Table A.3). Before
the first iteration the x_g normalisation of the actor-critic is set from --norm-steps
decisions of the initial policy (those decisions are not trained on, they are counted in
the budget). --iterations is the total to reach: --resume continues from OUT/checkpoint.pt
(model, optimizer, iteration, curriculum levels, RNG states; robots start fresh episodes)
up to it. --max-minutes stops early at an iteration boundary (the run stays resumable).
A progress bar over the iterations draws on stderr when it is a terminal (--no-progress:
none); the per-iteration log lines go to stdout either way.

Output safety: an OUT that holds a run (checkpoint.pt, metrics.csv or args.json) is
refused without --resume (continue it) or --force (start a new run there; the old
metrics.csv is kept as metrics.<unix time>.csv), and an existing --export file without
--force. An export-only call (--resume --iterations 0 --export, safe while the run goes
on) writes nothing into OUT. --smoke without --out writes into a fresh temporary folder.
metrics.csv rows are appended whole and synced; a truncated last row (a killed run) is
dropped on resume with a warning.

Outputs in OUT: checkpoint.pt (every iteration; snapshots/it_NNNNN.pt keep each
iteration's weights for --export-iteration), metrics.csv, TensorBoard events in
OUT/tb, ppo_curves.png, args.json. --export PATH writes the planner checkpoint and its
model card (gaitnet_planner.checkpoints) after the last iteration; it refuses a run whose
cost-map model was not a trained checkpoint.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field, replace
import json
import math
import os
from pathlib import Path
import platform
import re
import sys
import time
from typing import Any

from gaitnet_common.constants import SWING_DURATION_RANGE
from gaitnet_control.mpc import SOLVERS as MPC_SOLVERS
from gaitnet_planner.checkpoints import (
    checkpoint_meta,
    default_model_path,
    file_digest,
    load_costmap,
    load_gaitnet,
    save_checkpoint,
)
from gaitnet_planner.networks import (
    COST_COLUMN,
    CostMapModel,
    GaitNetActorCritic,
    GaitNetConfig,
    GaitNetObs,
)
from gaitnet_planner.observations import XG_CONTACT
from gaitnet_planner.policies import PlannerConfig, paired_costmap
import numpy as np
import torch

from gaitnet_training.cli import add_dataclass_arguments
from gaitnet_training.env import (
    FORWARD_COMMANDS,
    REWARD_TERMS,
    STRIP_COMMANDS,
    TERRAIN_CHOICES,
    CommandConfig,
    EnvConfig,
    EpisodeRecord,
    GaitNetVecEnv,
)
from gaitnet_training.outputs import (
    append_line,
    atomic_write_text,
    csv_line,
    drop_partial_line,
    refuse_existing,
    smoke_folder,
)
from gaitnet_training.ppo import PPO, PPOConfig, RolloutStorage
from gaitnet_training.ppo_report import THESIS_DECISIONS, read_metrics
from gaitnet_training.progress import progress_bar, say

RANDOM_COSTMAP = 'random'  # --costmap value: a freshly initialised (untrained) cost-map net
END_REASONS = ('time_out', 'terrain_out_of_bounds', 'bad_orientation',
               'root_height_below_minimum', 'foot_in_void', 'controller_damping',
               'physics_unstable')  # episode ends counted in metrics.csv (end_<reason>)
# --commands: the thesis' A.3 ranges, or the strip evaluation's forward walking only.
COMMAND_PRESETS = {'thesis': CommandConfig(), 'forward': FORWARD_COMMANDS,
                   'strip': STRIP_COMMANDS}
COMMAND_DESCRIPTIONS = {'thesis': 'per thesis A.3',
                        'forward': 'forward only (v_x in (0.05, 0.2) m/s; not A.3)',
                        'strip': 'one forward speed per episode (v_x in (0.05, 0.2) m/s, held '
                                 'and never zero, as the strip evaluation; not A.3)'}
TERRAIN_DESCRIPTIONS = {'curriculum': 'Curriculum void-grid tiles (4 x 4 m, thesis 3.4)',
                        'strip': "The evaluation's 1 m wide void strip (thesis 4.3) at the "
                                 "curriculum levels' void densities (not the thesis)",
                        'mixed': 'Half the robots (the even ones) on the curriculum void-grid '
                                 "tiles (4 x 4 m, thesis 3.4), half on the evaluation's 1 m "
                                 "wide void strip at the same levels' void densities under one "
                                 'held forward speed per episode (not the thesis)'}
# Flags a run must resume with (the env it trained in), with the value of older runs that
# did not record them.
RESUME_FIXED = {'overlap_min_speed': 0.0, 'terrain': 'curriculum', 'mpc_solver': 'osqp'}


@dataclass
class Args:
    """Command-line arguments (each field is a --flag; see --help)."""

    num_envs: int = field(default=8, metadata={'help': 'robots simulated in parallel'})
    steps_per_env: int = field(default=500, metadata={
        'help': 'decisions per robot per iteration (thesis 500 = 20 s)'})
    iterations: int = field(default=700, metadata={
        'help': 'total PPO iterations to reach (with --resume: including those done)'})
    seed: int = field(default=0, metadata={'help': 'seed of terrains, commands, noise, nets'})
    ablate_cost: bool = field(default=False, metadata={
        'help': 'Cost-Ablated GaitNet: the candidate cost input is zeroed'})
    fixed_duration: float | None = field(default=None, metadata={
        'help': 'Duration-Ablated GaitNet: this swing duration in s (thesis 0.247)'})
    costmap: str = field(default='', metadata={
        'help': f"cost-map checkpoint ('' = models/costmap.pt, '{RANDOM_COSTMAP}' = an "
                'untrained net, for development only)'})
    out: str = field(default='runs/gaitnet', metadata={'help': 'run directory'})
    resume: bool = field(default=False, metadata={'help': 'continue from OUT/checkpoint.pt'})
    force: bool = field(default=False, metadata={
        'help': 'start a new run in an OUT that holds one, and overwrite an existing --export'})
    init: str = field(default='', metadata={
        'help': 'start from this GaitNet checkpoint (e.g. pretrain_bc.py bc.pt): actor, '
                'critic encoders and x_g normalisation; its config must match the flags; '
                'without --costmap its own cost-map net is used'})
    smoke: bool = field(default=False, metadata={
        'help': 'tiny end-to-end run (2 robots, 2 iterations, short episodes)'})
    workers: int = field(default=1, metadata={
        'help': 'processes running the robots (1 = in this process)'})
    export: str = field(default='', metadata={
        'help': 'write the planner checkpoint + model card here after training'})
    export_iteration: int = field(default=0, metadata={
        'help': 'export the weights of this iteration (OUT/snapshots) instead of the last'})
    max_minutes: float = field(default=0.0, metadata={
        'help': 'stop at the first iteration boundary after this wall time (0 = no limit)'})
    norm_steps: int = field(default=25, metadata={
        'help': 'decisions per robot used for the x_g normalisation before iteration 1'})
    commands: str = field(default='thesis', metadata={
        'help': "command sampling: 'thesis' (A.3: v_x, v_y in (-0.2, 0.2) m/s, w_z in "
                "(-0.4, 0.4) rad/s) or 'forward' (the evaluation's task: v_x in (0.05, 0.2) "
                "m/s, no lateral or yaw command; both resample every 2.5-10 s, 5 %% zero) or "
                "'strip' (one forward speed in (0.05, 0.2) m/s held for the episode, as the "
                'strip evaluation)'})
    terrain: str = field(default='curriculum', metadata={
        'help': "'curriculum' (the thesis' 4 x 4 m void tiles) or 'strip' (the evaluation's "
                "1 m wide strip; the curriculum level sets its void density) or 'mixed' (even "
                'robots on tiles under --commands, odd robots on the strip under one held '
                'forward speed, as --commands strip; --num-envs even)'})
    mpc_solver: str = field(default='daqp', metadata={
        'help': "the controller's MPC QP solver in the env: 'daqp' (the deployed controller's "
                "default: dense, exact) or 'osqp' (sparse ADMM; agrees with DAQP within the "
                'tolerance of tests/control/test_mpc_solvers.py); recorded, fixed on resume '
                '(runs that did not record it used osqp)'})
    start_level: int = field(default=0, metadata={'help': 'initial curriculum level (0-9)'})
    episode_duration: float = field(default=20.0, metadata={'help': 'episode length, s'})
    top_k: int = field(default=8, metadata={'help': 'candidates per leg'})
    noise_std: float = field(default=0.05, metadata={'help': 'cost-map exploration noise'})
    overlap_min_speed: float = field(
        default=PlannerConfig.overlap_min_speed, metadata={
            'help': "the planner's overlap rule, m/s: no second leg lifts while one is in "
                    'swing below this commanded planar speed (default: the deployed '
                    "planner's; 0 = off, as the checkpoints trained before it)"})
    learning_rate: float = field(default=3e-4, metadata={'help': 'Adam learning rate'})
    desired_kl: float = field(default=0.0, metadata={
        'help': "> 0: rsl_rl's adaptive learning rate towards this KL per mini-batch "
                '(0 = the fixed --learning-rate, as Table A.3)'})
    entropy_coef: float = field(default=0.02, metadata={'help': 'entropy bonus weight'})
    gamma: float = field(default=0.99, metadata={'help': 'discount per decision'})
    lam: float = field(default=0.95, metadata={'help': 'GAE lambda'})
    epochs: int = field(default=8, metadata={'help': 'PPO epochs per iteration'})
    mini_batches: int = field(default=4, metadata={'help': 'PPO mini-batches per epoch'})
    anchor_coef: float = field(default=0.0, metadata={
        'help': 'with --init: weight of KL(init policy || policy) in the loss, which keeps a '
                'fine-tuned warm start near it (0 = off; not in the thesis)'})
    critic_warmup: int = field(default=0, metadata={
        'help': 'first iterations that train only the critic (actor frozen); meant for '
                '--init, whose critic is untrained'})
    no_tensorboard: bool = field(default=False, metadata={'help': 'skip TensorBoard logs'})
    no_progress: bool = field(default=False, metadata={
        'help': 'no progress bar over the iterations (none either when stderr is not a '
                'terminal)'})


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split('\n\n', 1)[1])
    add_dataclass_arguments(parser, Args)
    given = argv if argv is not None else sys.argv[1:]
    ns = parser.parse_args(argv)
    args = Args(**vars(ns))
    if args.smoke and not any(a == '--out' or a.startswith('--out=') for a in given):
        args.out = str(smoke_folder('train_ppo_smoke_'))
    if args.smoke:
        # Tiny values for every setting left at its default (explicit flags still win).
        smoke = {'num_envs': 2, 'steps_per_env': 6, 'iterations': 2, 'norm_steps': 2,
                 'episode_duration': 1.4, 'epochs': 2, 'mini_batches': 2}
        defaults = Args()
        for name, value in smoke.items():
            if getattr(args, name) == getattr(defaults, name):
                setattr(args, name, value)
    if args.num_envs < 1 or args.steps_per_env < 1 or args.iterations < 0:
        parser.error('--num-envs and --steps-per-env must be >= 1, --iterations >= 0')
    if args.commands not in COMMAND_PRESETS:
        parser.error(f'--commands must be one of {sorted(COMMAND_PRESETS)}')
    if args.terrain not in TERRAIN_CHOICES:
        parser.error(f'--terrain must be one of {list(TERRAIN_CHOICES)}')
    if args.terrain == 'mixed' and args.num_envs % 2:
        parser.error('--terrain mixed splits the robots in two: --num-envs must be even')
    if args.mpc_solver not in MPC_SOLVERS:
        parser.error(f'--mpc-solver must be one of {list(MPC_SOLVERS)}')
    if args.anchor_coef < 0 or (args.anchor_coef > 0 and not args.init):
        parser.error('--anchor-coef needs --init (the policy to stay near) and must be >= 0')
    if args.critic_warmup < 0:
        parser.error('--critic-warmup must be >= 0')
    if args.resume and args.force:
        parser.error('--resume continues the run in OUT, --force replaces it: pass one')
    for name in ('learning_rate', 'entropy_coef', 'gamma', 'lam', 'noise_std',
                 'episode_duration', 'max_minutes', 'desired_kl', 'overlap_min_speed'):
        value = getattr(args, name)
        if not math.isfinite(value) or value < 0:
            parser.error(f'--{name.replace("_", "-")} must be finite and >= 0, got {value}')
    lo, hi = SWING_DURATION_RANGE
    if args.fixed_duration is not None and not lo <= args.fixed_duration <= hi:
        parser.error(f'--fixed-duration must be in [{lo}, {hi}] s (the swing duration range)')
    return args


RUN_FILES = ('checkpoint.pt', 'metrics.csv', 'args.json')  # an OUT holding these is a run


def check_outputs(args: Args) -> None:
    """Refuse (exit 2) to replace an existing run or export file without the flags."""
    out = Path(args.out)
    if not args.resume and not args.force:
        held = [name for name in RUN_FILES if (out / name).exists()]
        if held:
            print(f'error: {out} holds a run ({", ".join(held)}): '
                  'pass --resume to continue it, --force to start a new run there, or choose '
                  'another --out', file=sys.stderr)
            raise SystemExit(2)
    if args.export and not args.force:
        refuse_existing([Path(args.export), Path(args.export).with_suffix('.md')],
                        what='--export file')
    # --resume --iterations 0 --export exports a run's weights; with no run there (a typo
    # in --out) it would export a fresh net. Without --resume it exports the --init or
    # fresh net on purpose.
    if (args.resume and args.export and args.iterations == 0
            and not (out / 'checkpoint.pt').is_file()):
        print(f'error: nothing to export: {out} holds no checkpoint.pt (check --out, or drop '
              '--resume to export the --init net)', file=sys.stderr)
        raise SystemExit(2)


def load_run_checkpoint(path: Path) -> dict[str, Any]:
    """OUT/checkpoint.pt with weights_only=True (tensors, numbers, strings, containers)."""
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        raise SystemExit(f'{path}: not a loadable train_ppo.py checkpoint ({type(exc).__name__}: '
                         f'{str(exc).splitlines()[0] if str(exc) else ""}); it may be truncated '
                         'or hold objects other than tensors and plain types') from None
    if not isinstance(payload, dict) or 'model' not in payload:
        raise SystemExit(f'{path}: not a train_ppo.py checkpoint (no model state)')
    return payload


# ----------------------------------------------------------------------------- helpers


def make_configs(args: Args) -> tuple[EnvConfig, GaitNetConfig, PPOConfig]:
    env_cfg = EnvConfig(num_envs=args.num_envs, seed=args.seed,
                        episode_duration=args.episode_duration, top_k=args.top_k,
                        noise_std=args.noise_std, workers=args.workers,
                        overlap_min_speed=args.overlap_min_speed, terrain=args.terrain,
                        mpc_solver=args.mpc_solver)
    env_cfg.curriculum.start_level = args.start_level
    env_cfg.commands = replace(COMMAND_PRESETS[args.commands])  # a copy per run
    net_cfg = GaitNetConfig(top_k=args.top_k, ablate_cost=args.ablate_cost,
                            fixed_duration=args.fixed_duration)
    ppo_cfg = PPOConfig(learning_rate=args.learning_rate, entropy_coef=args.entropy_coef,
                        gamma=args.gamma, lam=args.lam, num_learning_epochs=args.epochs,
                        num_mini_batches=args.mini_batches, desired_kl=args.desired_kl,
                        anchor_coef=args.anchor_coef)
    return env_cfg, net_cfg, ppo_cfg


def load_costmap_arg(spec: str, seed: int) -> tuple[CostMapModel, str]:
    """The cost-map model and a description of where it came from."""
    if spec == RANDOM_COSTMAP:
        torch.manual_seed(seed + 12345)
        return CostMapModel().eval(), 'UNTRAINED randomly initialised cost-map net (dev only)'
    path = Path(spec) if spec else default_model_path('costmap')
    digest = file_digest(path)[:12] if path.is_file() else '?'
    # A shipped net is named as the package's file, not by this machine's absolute path.
    shown = f'gaitnet_planner/models/{path.name}' if path.parent.name == 'models' else path
    return load_costmap(path), f'{shown} (sha256 {digest})'


def costmap_for(args: Args) -> str:
    """--costmap, or with --init and no --costmap the cost-map net the init was trained
    with (a GaitNet ranks the candidates of its own cost maps; another net's are out of
    distribution). An explicit --costmap other than the init's recorded one is refused."""
    if not args.init or args.costmap == RANDOM_COSTMAP:
        return args.costmap
    if not args.costmap:
        return str(paired_costmap(args.init))
    digest = str(checkpoint_meta(args.init).get('costmap_sha256') or '')
    if digest and not file_digest(args.costmap).startswith(digest):
        raise SystemExit(f'--costmap {args.costmap} is not the cost-map net --init '
                         f'{args.init} was trained with (sha256 {digest}); leave --costmap '
                         'out to use that one')
    return args.costmap


def update_threads(workers: int) -> int:
    """torch threads for the PPO update: one per rollout worker, at most the CPUs."""
    return max(1, min(workers, os.cpu_count() or 1))


def pearson(x: np.ndarray, y: np.ndarray) -> float:
    if x.size < 3 or np.std(x) < 1e-12 or np.std(y) < 1e-12:
        return math.nan
    return float(np.corrcoef(x, y)[0, 1])


def xg_normalization(xg: np.ndarray, min_std: float = 0.05
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """x_g mean and std from observations; the 0/1 contacts get a fixed 0.5 +- 0.5.

    The std floor keeps features that hardly vary in the first decisions (base height,
    tilt) from being blown up later, when they do vary (a robot falling).
    """
    x = torch.as_tensor(xg, dtype=torch.float32)
    mean, std = x.mean(0), x.std(0).clamp_min(min_std)
    mean[XG_CONTACT], std[XG_CONTACT] = 0.5, 0.5
    return mean, std


class Logger:
    """metrics.csv (appended on resume) + optional TensorBoard."""

    def __init__(self, out: Path, tensorboard: bool, fresh: bool = False) -> None:
        self.path = out / 'metrics.csv'
        if fresh and self.path.exists():  # --force: a new run keeps the old rows aside
            self.path.rename(self.path.with_suffix(f'.{int(time.time())}.csv'))
        drop_partial_line(self.path)
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self.writer = SummaryWriter(str(out / 'tb'))

    def log(self, row: dict[str, Any]) -> None:
        new = not self.path.exists()
        if not new:
            with self.path.open() as f:
                header = f.readline().strip().split(',')
            if header != list(row):
                new = True  # columns changed: start a fresh file (keep the old one)
                self.path.rename(self.path.with_suffix(f'.{int(time.time())}.csv'))
        with self.path.open('a', newline='') as f:
            if new:
                append_line(f, ','.join(row) + '\n')
            append_line(f, csv_line(row, list(row)))
        if self.writer is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and math.isfinite(v) and k != 'iteration':
                    self.writer.add_scalar(k, v, row['iteration'])
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def plot_curves(rows: list[dict[str, float]], path: Path, title: str) -> None:
    """Training curves PNG: reward, episode length, survival, level, swings, cost-logit r."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    if not rows:
        return
    it = [r['iteration'] for r in rows]
    panels = [('mean_reward', 'mean reward per decision'),
              ('ep_length', 'episode length (decisions)'),
              ('survival', 'survival of finished episodes'),
              ('level_mean', 'mean curriculum level'),
              ('swing_mean', 'swing duration (s), mean +- std'),
              ('negcost_logit_corr', 'corr(-candidate cost, logit) (Fig 4.14)')]
    fig, axes = plt.subplots(2, 4, figsize=(17, 6.5))
    panels.append(('decisions_per_s', 'decisions per second (wall)'))
    for ax, (key, label) in zip(axes.flat, panels):
        y = np.array([r.get(key, math.nan) for r in rows])
        ax.plot(it, y, '.-')
        if key == 'swing_mean':
            s = np.array([r.get('swing_std', math.nan) for r in rows])
            ax.fill_between(it, y - s, y + s, alpha=0.3)
        if key == 'decisions_per_s':
            ax.plot(it, [r.get('decisions_per_cpu_s', math.nan) for r in rows], '.-',
                    label='per CPU second')
            ax.legend(fontsize=8)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel('iteration')
        ax.grid(alpha=0.3)
    # Where the rollout time goes (last iteration), ms per decision; MPC is part of the
    # controller, so it is shown beside it rather than stacked.
    ax = axes.flat[-1]
    last = rows[-1]
    n_dec = max(last['decisions'] - (rows[-2]['decisions'] if len(rows) > 1 else 0), 1)
    stages = ['controller', 'mpc', 'physics', 'termination', 'heightmap', 'state',
              'candidates', 'network', 'reward', 'reset', 'update']
    ms = [1e3 * last.get(f't_{k}', math.nan) / n_dec for k in stages]
    ax.barh(stages[::-1], ms[::-1])
    ax.set_title('ms per decision by stage (last iteration)', fontsize=10)
    ax.grid(alpha=0.3, axis='x')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def save_state(path: Path, model: GaitNetActorCritic, ppo: PPO, env: GaitNetVecEnv,
               iteration: int, totals: dict[str, float], gens: dict[str, torch.Generator],
               args: Args) -> None:
    payload = {
        'model': model.state_dict(), 'model_config': model.cfg.to_dict(),
        'optimizer': ppo.optimizer.state_dict(), 'iteration': iteration, 'totals': totals,
        'env_state': env.get_state(),
        'generators': {k: g.get_state() for k, g in gens.items()},
        'torch_rng': torch.get_rng_state(), 'args': asdict(args)}
    tmp = path.with_name(path.name + '.tmp')
    torch.save(payload, tmp)
    tmp.replace(path)


# ----------------------------------------------------------------------------- training


def collect(env: GaitNetVecEnv, model: GaitNetActorCritic, obs: GaitNetObs, steps: int,
            gen: torch.Generator, storage: RolloutStorage | None
            ) -> tuple[GaitNetObs, dict[str, Any]]:
    """Run `steps` decisions of every robot; fill `storage` when given."""
    rewards, terms_sum = [], np.zeros(len(REWARD_TERMS))
    episodes: list[EpisodeRecord] = []
    costs, logits, durations, acted = [], [], [], 0
    xg = []
    t_net = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        with torch.no_grad():
            res = model.act(obs, generator=gen)
        t_net += time.perf_counter() - t0
        st = env.step(res.action.numpy())
        bootstrap = torch.zeros(env.num_envs)
        if st.terminal_obs is not None:
            t0 = time.perf_counter()
            with torch.no_grad():
                bootstrap[torch.from_numpy(st.terminal_index)] = model.value(st.terminal_obs)
            t_net += time.perf_counter() - t0
        done = torch.from_numpy(st.terminated | st.time_out)
        if storage is not None:
            storage.add(obs, res.action, res.log_prob, res.value,
                        torch.from_numpy(st.reward).float(), done, bootstrap)
        # Statistics: chosen swings, cost vs logit on footstep rows (Fig 4.14).
        index = res.action[:, 0].long()
        chosen_noop = obs.noaction.gather(1, index[:, None]).squeeze(1)
        step_rows = ~chosen_noop
        acted += int(step_rows.sum())
        durations.append(res.action[step_rows, 1].clamp(*SWING_DURATION_RANGE).numpy())
        valid = ~obs.noaction
        costs.append(obs.candidates[..., COST_COLUMN][valid].numpy())
        logits.append(res.logits[valid].numpy())
        xg.append(obs.xg.numpy())
        rewards.append(st.reward)
        terms_sum += st.terms.sum(axis=0)
        episodes += st.episodes
        obs = st.obs
    dur = np.concatenate(durations) if durations else np.zeros(0)
    n = steps * env.num_envs
    stats = {'rewards': np.stack(rewards), 'terms': terms_sum / n, 'episodes': episodes,
             'swing_mean': float(dur.mean()) if dur.size else math.nan,
             'swing_std': float(dur.std()) if dur.size else math.nan,
             'action_rate': acted / n,
             # Thesis Fig 4.14: corr(-cost, logit) over every footstep candidate row.
             'negcost_logit_corr': pearson(-np.concatenate(costs), np.concatenate(logits)),
             'xg': np.concatenate(xg), 't_net': t_net}
    return obs, stats


def terrain_survival(eps: list[Any]) -> dict[str, float]:
    """survival_curriculum and survival_strip of a 'mixed' run's finished episodes."""
    out = {}
    for kind in ('curriculum', 'strip'):
        mine = [e.survived for e in eps if e.terrain == kind]
        out[f'survival_{kind}'] = float(np.mean(mine)) if mine else math.nan
    return out


def init_ppo_decisions(init: str) -> int:
    """PPO decisions the --init checkpoint had already been trained with (0 for a BC net).

    A PPO export records its own (training_decisions, with meta 'totals') and, from this
    version on, ppo_decisions_total: its own plus its init's, so a staged run's card states
    the whole budget of the policy it ships. An export written before ppo_decisions_total
    existed adds its own init's, followed while that file is at hand."""
    seen: set[str] = set()
    total = 0
    while init and init not in seen and Path(init).is_file():
        seen.add(init)
        meta = checkpoint_meta(init)
        metrics = meta.get('metrics') or {}
        if 'ppo_decisions_total' in metrics:
            return total + int(metrics['ppo_decisions_total'])
        if 'totals' not in meta:  # not a PPO export: a behaviour clone
            break
        total += int(metrics.get('training_decisions', meta['totals'].get('decisions', 0)))
        init = str((meta.get('training_args') or {}).get('init') or '')
    return total


def export(args: Args, model: GaitNetActorCritic, totals: dict[str, float],
           rows: list[dict[str, float]], costmap_desc: str, env_cfg: EnvConfig,
           ppo_cfg: PPOConfig, training_args: dict[str, Any] | None = None) -> Path:
    if args.costmap == RANDOM_COSTMAP:
        raise SystemExit('refusing to export: the run used an untrained cost-map net')
    last = rows[-1] if rows else {}
    tail = rows[-5:]

    def tail_mean(key: str) -> float:
        vals = [r[key] for r in tail if math.isfinite(r.get(key, math.nan))]
        return round(float(np.mean(vals)), 4) if vals else math.nan

    variant = ('Cost-Ablated' if args.ablate_cost else
               f'Duration-Ablated ({args.fixed_duration} s)' if args.fixed_duration else
               'GaitNet')
    metrics = {
        'iterations': int(totals['iteration']),
        'training_decisions': int(totals['decisions']),
        'normalisation_decisions': int(totals['norm_decisions']),
        'physics_ticks': int(totals['ticks']),
        'wall_time_h': round(totals['wall_s'] / 3600.0, 3),
        'thesis_budget_decisions': THESIS_DECISIONS,
        'budget_fraction_of_thesis': f"{totals['decisions'] / THESIS_DECISIONS:.2e}",
        'last5_mean_reward': tail_mean('mean_reward'),
        'last5_ep_length': tail_mean('ep_length'),
        'last5_survival': tail_mean('survival'),
        'last5_level_mean': tail_mean('level_mean'),
        'last5_swing_mean_s': tail_mean('swing_mean'),
        'last5_swing_std_s': tail_mean('swing_std'),
        'last5_action_rate': tail_mean('action_rate'),
        'last5_negcost_logit_corr': tail_mean('negcost_logit_corr'),
        'final_decisions_per_s': round(last.get('decisions_per_s', math.nan), 2),
    }
    ta = training_args or asdict(args)
    before = init_ppo_decisions(ta.get('init', ''))
    metrics['ppo_decisions_total'] = int(totals['decisions']) + before
    metrics['ppo_budget_fraction_of_thesis'] = (
        f"{metrics['ppo_decisions_total'] / THESIS_DECISIONS:.2e}")
    data = (f'{variant} trained with PPO by training/train_ppo.py in the in-process MuJoCo '
            f'environment (gaitnet_training/env.py): {ta["num_envs"]} robots x '
            f'{ta["steps_per_env"]} decisions per iteration, {int(totals["iteration"])} '
            f'iterations = {int(totals["decisions"])} decisions '
            f'({totals["decisions"] / THESIS_DECISIONS:.2%} of the thesis\' ~35 M), '
            f'{totals["wall_s"] / 3600:.2f} h wall time on {platform.node()} '
            f'({os.cpu_count()} CPUs, shared). '
            f'{TERRAIN_DESCRIPTIONS[ta.get("terrain", "curriculum")]}, '
            f'{"tile commands" if ta.get("terrain") == "mixed" else "commands"} '
            f'{COMMAND_DESCRIPTIONS[ta.get("commands", "thesis")]}, rewards A.1 '
            f'(x dt = {env_cfg.decision_dt} s), terminations A.2. '
            f'Cost maps: {costmap_desc}.')
    if ta.get('init'):
        init_data = str(checkpoint_meta(ta['init']).get('data', ''))
        data += (f' Fine-tuned from --init {ta["init"]}: {ta.get("critic_warmup", 0)} '
                 'critic-only iterations first, then PPO with learning rate '
                 f'{ta["learning_rate"]:g} (adaptive to KL {ta.get("desired_kl", 0):g}; 0 = '
                 f'fixed), entropy coefficient {ta["entropy_coef"]:g}, anchor '
                 f'{ta.get("anchor_coef", 0):g} x KL(init || policy), curriculum start level '
                 f'{ta["start_level"]}, top {ta["top_k"]} candidates per leg. '
                 + (f"With the init's {before} PPO decisions, the policy has had "
                    f'{metrics["ppo_decisions_total"]} '
                    f'({metrics["ppo_decisions_total"] / THESIS_DECISIONS:.2%} of the '
                    "thesis' budget). " if before else '')
                 + f'The init: {init_data}')
    terrains = {'strip': 'strip terrain at the curriculum levels',
                'mixed': 'curriculum tiles and the strip, pooled; metrics.csv splits '
                         'survival by terrain'}
    terrain = terrains.get(ta.get('terrain', 'curriculum'), 'curriculum terrain')
    notes = (f'Training metrics are from the training rollouts (stochastic policy, {terrain}, '
             'sampled commands), not the thesis evaluation protocol: run training/evaluate.py for '
             'survival on the strip grid. The budget is orders of magnitude below the '
             "thesis' (see ppo_budget_fraction_of_thesis, with the init's PPO decisions): "
             'treat this checkpoint as an early PPO snapshot, not a reproduction of the '
             'thesis results.')
    digest = re.search(r'sha256 ([0-9a-f]+)', costmap_desc)
    meta = {'costmap_sha256': digest.group(1) if digest else '',
            'args': asdict(args), 'training_args': training_args or asdict(args),
            'env_config': env_cfg.to_dict(),
            'ppo_config': ppo_cfg.to_dict(), 'totals': totals}
    path = save_checkpoint(args.export, model, data=data, metrics=metrics, meta=meta,
                           notes=notes)
    return path


def train(args: Args) -> dict[str, Any]:
    torch.set_num_threads(1)
    check_outputs(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / 'checkpoint.pt'
    env_cfg, net_cfg, ppo_cfg = make_configs(args)
    costmap, costmap_desc = load_costmap_arg(costmap_for(args), args.seed)
    print(f'cost maps: {costmap_desc}', flush=True)

    torch.manual_seed(args.seed)
    model = GaitNetActorCritic(net_cfg)
    gens = {'act': torch.Generator().manual_seed(args.seed + 1),
            'ppo': torch.Generator().manual_seed(args.seed + 2)}
    # The anchor's reference: the --init policy, frozen (loaded again on --resume).
    reference = load_gaitnet(args.init) if args.anchor_coef > 0 else None
    ppo = PPO(model, ppo_cfg, generator=gens['ppo'], reference=reference)
    env = GaitNetVecEnv(env_cfg, costmap)
    totals = {'iteration': 0, 'decisions': 0, 'norm_decisions': 0, 'ticks': 0, 'wall_s': 0.0}
    resumed = False
    training_args: dict[str, Any] = asdict(args)  # of the last run that trained (meta)
    if args.resume and ckpt_path.exists():
        payload = load_run_checkpoint(ckpt_path)
        if payload['model_config'] != net_cfg.to_dict():
            raise SystemExit(f'{ckpt_path}: model config differs from the arguments')
        # A run resumes only in the env it trained in. Runs from before a flag have no
        # entry and trained with the value given here (no overlap rule, curriculum tiles).
        for name, before in RESUME_FIXED.items():
            trained, now = payload.get('args', {}).get(name, before), getattr(args, name)
            if trained != now:
                raise SystemExit(f'{ckpt_path}: trained with --{name.replace("_", "-")} '
                                 f'{trained}, not {now}; pass that value to resume it')
        model.load_state_dict(payload['model'])
        ppo.optimizer.load_state_dict(payload['optimizer'])
        totals = dict(payload['totals'])
        env.set_state(payload['env_state'])
        for k, g in gens.items():
            g.set_state(payload['generators'][k])
        torch.set_rng_state(payload['torch_rng'])
        resumed = True
        training_args = payload.get('args', training_args)
        print(f'resumed {ckpt_path} at iteration {totals["iteration"]}', flush=True)
    elif args.resume:
        print(f'no {ckpt_path}: starting a new run', flush=True)
    # An export-only call (--resume --iterations 0 --export, also while the run goes on)
    # reads the run folder and writes nothing there: args.json stays the training command's.
    trains = not resumed or totals['iteration'] < args.iterations
    metrics_path = out / 'metrics.csv'
    logger = None
    if trains:
        atomic_write_text(out / 'args.json', json.dumps(asdict(args), indent=2))
        logger = Logger(out, tensorboard=not args.no_tensorboard, fresh=not resumed)
    wall0 = time.perf_counter()
    wall_base = totals['wall_s']
    obs = env.reset()
    if not resumed and args.init:
        init = load_gaitnet(args.init)
        if init.cfg.to_dict() != net_cfg.to_dict():
            raise SystemExit(f'--init {args.init}: its config {init.cfg.to_dict()} differs '
                             f'from the arguments {net_cfg.to_dict()} (--top-k, ablations)')
        model.load_state_dict(init.state_dict())
        print(f'initialised from {args.init}', flush=True)
    elif not resumed:
        # x_g normalisation from the initial policy's observations (not trained on).
        obs, stats = collect(env, model, obs, args.norm_steps, gens['act'], None)
        model.set_normalization(*xg_normalization(stats['xg']))
        totals['norm_decisions'] = args.norm_steps * args.num_envs
        env.take_timing()
    storage = RolloutStorage(args.steps_per_env, args.num_envs, net_cfg.num_candidates,
                             net_cfg.state_dim, obs.candidates.shape[-1])
    title = (f'PPO {Path(args.out).name}: {args.num_envs} robots x {args.steps_per_env} '
             f'decisions / iteration')
    if totals['iteration'] < args.iterations:
        training_args = asdict(args)
    bar = progress_bar(args.no_progress, total=args.iterations,
                       initial=int(totals['iteration']), unit='it', desc=Path(args.out).name)
    while totals['iteration'] < args.iterations:
        if args.max_minutes > 0 and time.perf_counter() - wall0 > 60 * args.max_minutes:
            say(bar, '--max-minutes reached: stopping (resumable)')
            break
        t_iter = time.perf_counter()
        cpu0 = time.process_time()
        storage.clear()
        obs, stats = collect(env, model, obs, args.steps_per_env, gens['act'], storage)
        t_roll = time.perf_counter() - t_iter
        cpu_roll = time.process_time() - cpu0
        with torch.no_grad():
            last_values = model.value(obs)
        storage.compute_returns(last_values, ppo_cfg.gamma, ppo_cfg.lam)
        t0 = time.perf_counter()
        warmup = totals['iteration'] < args.critic_warmup
        # The rollout workers wait during the update: it may use their cores (bench_env:
        # 5.5 s on 1 thread, 3.0 s on 2 for 1024 decisions).
        torch.set_num_threads(update_threads(args.workers))
        upd = ppo.update(storage, value_only=warmup)
        torch.set_num_threads(1)
        t_update = time.perf_counter() - t0
        timing, ticks = env.take_timing()
        n_dec = args.steps_per_env * args.num_envs
        totals['iteration'] += 1
        totals['decisions'] += n_dec
        totals['ticks'] += ticks
        totals['wall_s'] = wall_base + time.perf_counter() - wall0
        eps = stats['episodes']
        it_time = time.perf_counter() - t_iter
        row: dict[str, Any] = {
            'iteration': int(totals['iteration']), 'decisions': int(totals['decisions']),
            'wall_s': round(totals['wall_s'], 2),
            'mean_reward': float(stats['rewards'].mean()),
            'episodes': len(eps),
            'ep_return': float(np.mean([e.ret for e in eps])) if eps else math.nan,
            'ep_length': float(np.mean([e.length for e in eps])) if eps else math.nan,
            'survival': float(np.mean([e.survived for e in eps])) if eps else math.nan,
            **(terrain_survival(eps) if args.terrain == 'mixed' else {}),
            'level_mean': float(env.levels.mean()), 'level_max': int(env.levels.max()),
            'decisions_per_s': n_dec / t_roll, 'steps_per_s': n_dec / it_time,
            # per CPU second of this process: independent of other load. Only with
            # workers = 1: the worker processes' CPU time is not visible here.
            'decisions_per_cpu_s': (n_dec / max(cpu_roll, 1e-9) if args.workers == 1
                                    else math.nan),
            'ticks_per_s': ticks / t_roll, 'action_rate': stats['action_rate'],
            'swing_mean': stats['swing_mean'], 'swing_std': stats['swing_std'],
            'negcost_logit_corr': stats['negcost_logit_corr'],
            'critic_warmup': int(warmup),
        }
        for reason in END_REASONS:
            row[f'end_{reason}'] = (sum(e.reason == reason for e in eps) / len(eps)
                                    if eps else math.nan)
        row.update({f'r_{k}': float(v) for k, v in zip(REWARD_TERMS, stats['terms'])})
        row.update({f'ppo_{k}': v for k, v in upd.items()})
        row.update({f't_{k}': round(v, 3) for k, v in timing.items()})
        row['t_network'] = round(stats['t_net'], 3)
        row['t_update'] = round(t_update, 3)
        row['t_rollout'] = round(t_roll, 3)
        if logger is None:  # the loop runs only when this call trains
            raise RuntimeError('no metrics logger in a training call')
        logger.log(row)
        save_state(ckpt_path, model, ppo, env, int(totals['iteration']), totals, gens, args)
        snap_dir = out / 'snapshots'
        snap_dir.mkdir(exist_ok=True)
        snap = snap_dir / f"it_{int(totals['iteration']):05d}.pt"
        torch.save({'model': model.state_dict(), 'totals': dict(totals)}, snap.with_suffix('.tmp'))
        snap.with_suffix('.tmp').replace(snap)
        plot_curves(read_metrics(metrics_path), out / 'ppo_curves.png', title)
        say(bar, f"it {row['iteration']:4d} dec {row['decisions']:8d} "
                 f"r {row['mean_reward']:+.4f} len {row['ep_length']:6.1f} "
                 f"surv {row['survival']:.2f} lvl {row['level_mean']:.2f} "
                 f"act {row['action_rate']:.2f} swing {row['swing_mean']:.3f} "
                 f"corr {row['negcost_logit_corr']:+.2f} {row['decisions_per_s']:.1f} dec/s "
                 f"kl {upd.get('approx_kl', math.nan):.4f}")
        bar.set_postfix(surv=f"{row['survival']:.2f}", lvl=f"{row['level_mean']:.2f}",
                        refresh=False)
        bar.update()
    bar.close()
    if logger is not None:
        logger.close()
    env.close()
    result: dict[str, Any] = {'totals': totals, 'out': str(out)}
    if args.export:
        # metrics.csv may already hold rows of iterations past the loaded weights (a run that
        # goes on while this exports): the card describes the weights' own iterations.
        rows = [r for r in read_metrics(metrics_path) if r['iteration'] <= totals['iteration']]
        if args.export_iteration > 0:
            # Export an earlier iteration's weights (equal budgets across variants).
            snap = torch.load(out / 'snapshots' / f'it_{args.export_iteration:05d}.pt',
                              map_location='cpu', weights_only=True)
            model.load_state_dict(snap['model'])
            totals = dict(snap['totals'])
            rows = [r for r in rows if r['iteration'] <= args.export_iteration]
        result['export'] = str(export(args, model, totals, rows, costmap_desc, env_cfg,
                                      ppo_cfg, training_args))
        print(f'exported {result["export"]}', flush=True)
    return result


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    train(args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
