"""Train the footstep cost-map network (thesis 3.3.1-3.3.2) on collect_costmaps.py bags.

    python training/train_costmap.py --data data/costmaps --force   # the shipped model
    python training/train_costmap.py --data /tmp/cm --out /tmp/cm/costmap.pt --smoke

An existing checkpoint, model card or figure is never overwritten without --force (the
default --out is the planner's shipped models/costmap.pt). A --smoke run without --out
writes into a fresh temporary folder.

Reads every closed bag shard in DATA (the MCAP reader of gaitnet_training.bagio), drops the
samples withdrawn on /costmap/discard, splits train/validation by search tree (worker,
tree: the states of one tree descend from each other and never straddle the split), fits
the x_c normalisation on the training part plus its left-right mirror image, and trains the
four per-leg nets of gaitnet_planner.networks.CostMapModel with MSE, AdamW (lr 1e-3),
ReduceLROnPlateau and early stopping on the validation MSE (the best epoch is kept). Writes
the checkpoint and model card with gaitnet_planner.checkpoints, and figures: ground truth
vs prediction for a typical and a hard validation sample (cf. thesis Figures 4.1/4.2), the
foot-position coverage of the data set (cf. Figure 3.9) and the learning curves.

Metrics: validation MSE on the [0, 1] maps, and the within-one-cell rate: the share of
(sample, leg) maps whose predicted best cell is within Chebyshev distance 1 of the true best
cell (maps whose cells all failed have no best cell and are left out), per leg and overall,
next to the rate of a constant predictor (the mean training map) for reference, and the
regret: the true normalised cost of the predicted best cell (0 = the true best).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import json
from pathlib import Path
import sys
import time
from typing import Any

from gaitnet_common.constants import LEG_NAMES, NOMINAL_FOOT_XY, NUM_LEGS
from gaitnet_planner.checkpoints import git_commit, load_costmap, save_checkpoint
from gaitnet_planner.networks import CostMapConfig, CostMapModel
import numpy as np
import torch
from torch import nn

from gaitnet_training import bagio
from gaitnet_training.cli import parse_dataclass
from gaitnet_training.collect_costmaps import (
    DISCARD_TOPIC,
    GRID,
    PITCH,
    SAMPLE_TOPIC,
    read_state,
    unpack_sample,
)
from gaitnet_training.costs import normalize_joint
from gaitnet_training.outputs import refuse_existing, smoke_folder
from gaitnet_training.paths import REPO

DEFAULT_OUT = REPO / 'ros2_ws/src/gaitnet_planner/models/costmap.pt'


@dataclass
class Args:
    data: str = 'data/costmaps'
    """folder of collect_costmaps.py bag shards"""
    out: str = ''
    """checkpoint path, the model card is written beside it as .md ('' = the shipped
    models/costmap.pt; with --smoke a temporary folder)"""
    figures: str = str(REPO / 'docs/figures')
    """folder for costmap_*.png ('' = no figures)"""
    seed: int = 0
    """seed of the split, the initialisation and the batch order"""
    val_fraction: float = 0.15
    """share of the samples (whole trees) held out for validation"""
    batch_size: int = 32
    """minibatch size"""
    lr: float = 1e-3
    """AdamW learning rate"""
    weight_decay: float = 1e-2
    """AdamW weight decay"""
    max_epochs: int = 3000
    """epoch limit"""
    plateau_patience: int = 40
    """epochs without validation improvement before the LR is halved"""
    early_stop_patience: int = 150
    """epochs without validation improvement before training stops"""
    min_std: float = 0.02
    """floor of the x_c normalisation std (inputs nearly constant in a small training set,
    e.g. one command u per tree, must not blow up on validation inputs)"""
    mirror: bool = True
    """add the left-right mirror image of every training sample (validation untouched)"""
    normalization: str = 'joint'
    """label normalisation of each sample's raw costs: 'joint' = the four legs' grids as one
    cost map to [0, 1] (thesis Fig 3.5; costs compare across legs, as the single-leg baseline
    and GaitNet need), 'per_leg' = each grid on its own (the collector's stored maps)"""
    """floor of the x_c normalisation std"""
    data_notes: str = ''
    """extra text for the model card's data section (how the data set was collected)"""
    smoke: bool = False
    """tiny run for tests: 20 epochs, no figures unless --figures is given explicitly"""
    force: bool = False
    """overwrite an existing checkpoint, model card and figures"""


# ----------------------------------------------------------------------------- data


@dataclass
class Dataset:
    xc: np.ndarray  # (N, 18) float32
    maps: np.ndarray  # (N, 4, 5, 5) float32 in [0, 1]
    costs: np.ndarray  # (N, 4, 5, 5) raw, inf = failed
    group: np.ndarray  # (N,) int: tree id for the split
    meta: list[dict[str, int]]
    shards: int
    discarded: int
    collect_seconds: float | None


def shard_folders(data: Path) -> list[Path]:
    """Closed shards (metadata.yaml written at close) in name order."""
    return sorted(p for p in data.glob('w*_s*') if (p / 'metadata.yaml').is_file())


def collect_seconds(path: Path) -> float:
    """The collection wall time recorded in a collect_costmaps.py search state."""
    try:
        return float(read_state(path).collect_seconds)
    except ValueError as exc:  # read_state's restricted unpickler refused or failed
        raise SystemExit(f'train_costmap: error: {exc}') from None


def load_dataset(data: Path) -> Dataset:
    rows: dict[tuple[int, int], dict[str, Any]] = {}
    withdrawn: set[tuple[int, int]] = set()
    shards = shard_folders(data)
    for shard in shards:
        worker = int(shard.name.split('_s')[0][1:])
        for m in bagio.read_messages(shard, topics=[SAMPLE_TOPIC, DISCARD_TOPIC]):
            if m.topic == DISCARD_TOPIC:
                withdrawn.update((worker, int(n)) for n in m.msg.data)
            else:
                s = unpack_sample(m.msg.data)
                rows[(s['meta']['worker'], s['meta']['node'])] = s
    keep = [k for k in sorted(rows) if k not in withdrawn]
    if not keep:
        raise SystemExit(f'{data}: no samples in {len(shards)} closed shards')
    samples = [rows[k] for k in keep]
    groups: dict[tuple[int, int], int] = {}
    group = [groups.setdefault((s['meta']['worker'], s['meta']['tree']), len(groups))
             for s in samples]
    seconds = 0.0
    for path in data.glob('w*_state.pkl'):
        seconds += collect_seconds(path)
    return Dataset(
        xc=np.stack([s['xc'] for s in samples]).astype(np.float32),
        maps=np.stack([s['maps'] for s in samples]).astype(np.float32),
        costs=np.stack([s['costs'] for s in samples]),
        group=np.array(group), meta=[s['meta'] for s in samples], shards=len(shards),
        discarded=len(withdrawn & set(rows)), collect_seconds=seconds or None)


def split_by_group(group: np.ndarray, fraction: float, seed: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Indices (train, val): whole groups to val, in random order, until `fraction` is met.

    With a single group (tiny smoke data) both parts are the whole set.
    """
    ids = np.unique(group)
    if len(ids) < 2:
        idx = np.arange(len(group))
        return idx, idx
    rng = np.random.default_rng(seed)
    val_groups: list[int] = []
    target = fraction * len(group)
    for g in rng.permutation(ids):
        if np.isin(group, val_groups).sum() >= target:
            break
        val_groups.append(int(g))
    if len(val_groups) == len(ids):
        val_groups.pop()
    is_val = np.isin(group, val_groups)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


MIRROR_LEGS = [1, 0, 3, 2]  # FL <-> FR, RL <-> RR
# x_c sign under y -> -y: foot y, v_y, w_x, w_z, u_vy, u_wz flip.
MIRROR_SIGN = np.array([1, -1] * 4 + [1] + [1, -1, 1] + [-1, 1, -1] + [1, -1, -1],
                       dtype=np.float32)


def mirror(xc: np.ndarray, maps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The left-right mirror image of samples: x_c (N, 18), maps (N, 4, 5, 5).

    Legs swap sides and the maps flip along dy (columns); the Go1 model and the controller
    are left-right symmetric, so the mirrored step has the mirrored cost.
    """
    feet = xc[:, :8].reshape(-1, 4, 2)[:, MIRROR_LEGS].reshape(-1, 8)
    out = np.concatenate([feet, xc[:, 8:]], axis=1) * MIRROR_SIGN
    return out.astype(np.float32), maps[:, MIRROR_LEGS, :, ::-1].copy()


# ----------------------------------------------------------------------------- metrics


def best_cells(maps: np.ndarray) -> np.ndarray:
    """(..., 5, 5) -> (..., 2) row, col of the lowest cost."""
    flat = maps.reshape(*maps.shape[:-2], -1).argmin(-1)
    return np.stack(np.unravel_index(flat, maps.shape[-2:]), axis=-1)


def within_one_cell(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 5, 5) each -> (hit (N, 4) bool, valid (N, 4) bool): Chebyshev <= 1 between
    the best cells; a truth map without a best cell (all cells 1.0, all failed) is invalid."""
    dist = np.abs(best_cells(pred) - best_cells(truth)).max(-1)
    valid = truth.reshape(*truth.shape[:2], -1).min(-1) < 1.0
    return (dist <= 1) & valid, valid


def regret(pred: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> float:
    """Mean true normalised cost of the predicted best cell (0 = always the true best)."""
    b = best_cells(pred)
    n, legs = np.indices(b.shape[:2])
    chosen = truth[n, legs, b[..., 0], b[..., 1]]
    return float(chosen[valid].mean()) if valid.any() else float('nan')


def rates(hit: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    out = {f'within_one_cell_{LEG_NAMES[leg]}':
           float(hit[:, leg].sum() / max(valid[:, leg].sum(), 1)) for leg in range(NUM_LEGS)}
    out['within_one_cell'] = float(hit.sum() / max(valid.sum(), 1))
    return out


# ----------------------------------------------------------------------------- figures


def plot_examples(path: Path, truth: np.ndarray, pred: np.ndarray, mse: np.ndarray) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    order = np.argsort(mse)
    picks = [('typical', int(order[len(order) // 2])), ('hard', int(order[-1]))]
    fig, axes = plt.subplots(4, NUM_LEGS, figsize=(9, 9.2), constrained_layout=True)
    ext = (GRID - 1) / 2 * PITCH + PITCH / 2
    for p, (name, i) in enumerate(picks):
        for r, (what, maps) in enumerate((('truth', truth), ('prediction', pred))):
            for leg in range(NUM_LEGS):
                ax = axes[2 * p + r, leg]
                # rows = dx (forward, drawn upwards), columns = dy (left, drawn leftwards)
                im = ax.imshow(maps[i, leg], origin='lower', cmap='viridis', vmin=0, vmax=1,
                               extent=(-ext, ext, -ext, ext))
                ax.invert_xaxis()
                b = best_cells(maps[i, leg])
                c = (np.asarray(b) - (GRID - 1) / 2) * PITCH
                ax.plot(c[1], c[0], 'r+', ms=12, mew=2)  # best cell
                ax.set_title(f'{name} {what}: {LEG_NAMES[leg]}', fontsize=8)
                ax.tick_params(labelsize=6)
                if leg == 0:
                    ax.set_ylabel('dx (m)', fontsize=7)
                if r == 1:
                    ax.set_xlabel('dy (m)', fontsize=7)
        axes[2 * p, 0].annotate(f'sample MSE {mse[i]:.4f}', (0, 1.25),
                                xycoords='axes fraction', fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.6, label='normalised cost (dark = better)')
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_coverage(path: Path, xc: np.ndarray) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 5.5), constrained_layout=True)
    feet = xc[:, :8].reshape(-1, NUM_LEGS, 2)
    span = (GRID - 1) / 2 * PITCH + PITCH / 2
    colours = ('Blues', 'Oranges', 'Greens', 'Reds')
    for leg in range(NUM_LEGS):
        nx, ny = NOMINAL_FOOT_XY[leg]
        h, xe, ye = np.histogram2d(feet[:, leg, 0], feet[:, leg, 1], bins=30,
                                   range=((nx - span, nx + span), (ny - span, ny + span)))
        ax.pcolormesh(ye, xe, np.ma.masked_equal(h, 0), cmap=colours[leg], vmin=0,
                      alpha=0.85)
        cells = (np.arange(GRID) - (GRID - 1) / 2) * PITCH
        gx, gy = np.meshgrid(nx + cells, ny + cells, indexing='ij')
        ax.plot(gy.ravel(), gx.ravel(), '.', ms=3, color=plt.get_cmap(colours[leg])(0.8),
                label=f'{LEG_NAMES[leg]} grid cells')
    ax.set_xlabel('y, base frame (m), left is +')
    ax.set_ylabel('x, base frame (m), forward is +')
    ax.invert_xaxis()
    ax.set_aspect('equal')
    ax.legend(fontsize=7, loc='center')
    ax.set_title(f'foot positions at the start states ({len(xc)} samples)', fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(path: Path, history: list[tuple[float, float, float]]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    h = np.array(history)
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    ax.semilogy(h[:, 0], label='train MSE')
    ax.semilogy(h[:, 1], label='validation MSE')
    ax.set_xlabel('epoch')
    ax.legend()
    ax2 = ax.twinx()
    ax2.semilogy(h[:, 2], 'k:', lw=0.8)
    ax2.set_ylabel('learning rate (dotted)')
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- main


def _shown(path: str) -> str:
    """A path as the card shows it: relative to the repository when inside it."""
    try:
        return str(Path(path).resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def reproduce_text(args: Args, aggregated: bool) -> str:
    """The card's closing lines: how the data came about, this run's command, its figures."""
    data = _shown(args.data)
    readme = Path(args.data) / 'README.md'
    collect = (f'the data as collected in `{data}` (its README.md gives the collection '
               'commands)' if readme.is_file() else
               f'`python training/collect_costmaps.py --out {data}` (optionally stopped and '
               'continued with `--resume`)')
    if aggregated:
        collect += (f', `python training/aggregate_costmaps.py --data {data}` with the '
                    'previous checkpoint as models/costmap.pt')
    command = f'python training/train_costmap.py --data {data} --out {_shown(args.out)}'
    defaults = Args()
    for name in ('seed', 'val_fraction', 'batch_size', 'lr', 'weight_decay', 'max_epochs',
                 'plateau_patience', 'early_stop_patience', 'min_std', 'normalization'):
        if getattr(args, name) != getattr(defaults, name):
            command += f" --{name.replace('_', '-')} {getattr(args, name)}"
    if not args.mirror:
        command += ' --no-mirror'
    if args.figures != defaults.figures:
        command += f" --figures {_shown(args.figures) if args.figures else repr('')}"
    figures = (f'Figures: {_shown(args.figures)}/costmap_examples.png (typical = median '
               'validation sample MSE, hard = worst), costmap_coverage.png, '
               'costmap_training.png.' if args.figures else 'Figures: none written.')
    return f'Reproduce: {collect}, then `{command}`.\n\n{figures}'


def main(argv: list[str] | None = None) -> int:
    args = parse_dataclass(Args, argv, __doc__)
    given = argv if argv is not None else sys.argv
    if args.smoke:
        args.max_epochs = 20
        if not any(a == '--figures' or a.startswith('--figures=') for a in given):
            args.figures = ''
    if not args.out:
        args.out = (str(smoke_folder('train_costmap_smoke_') / 'costmap.pt') if args.smoke
                    else str(DEFAULT_OUT))
    if not Path(args.data).is_dir():
        raise SystemExit(f'train_costmap: error: --data {args.data} is not a folder')
    if not args.force:
        figures = ([Path(args.figures) / f'costmap_{n}.png'
                    for n in ('examples', 'coverage', 'training')] if args.figures else [])
        refuse_existing([Path(args.out), Path(args.out).with_suffix('.md'), *figures])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    t0 = time.monotonic()

    ds = load_dataset(Path(args.data))
    if args.normalization == 'joint':
        ds.maps = np.stack([normalize_joint(c) for c in ds.costs]).astype(np.float32)
    elif args.normalization != 'per_leg':
        raise SystemExit(f"--normalization must be 'joint' or 'per_leg', "
                         f'got {args.normalization!r}')
    train_idx, val_idx = split_by_group(ds.group, args.val_fraction, args.seed)
    print(f'train_costmap: {len(ds.xc)} samples ({ds.discarded} withdrawn) from {ds.shards} '
          f'shards, {len(np.unique(ds.group))} trees; train {len(train_idx)}, '
          f'val {len(val_idx)}', flush=True)
    xc = torch.from_numpy(ds.xc)
    maps = torch.from_numpy(ds.maps)
    xt, yt, xv, yv = xc[train_idx], maps[train_idx], xc[val_idx], maps[val_idx]
    if args.mirror:
        mx, my = mirror(ds.xc[train_idx], ds.maps[train_idx])
        xt, yt = torch.cat([xt, torch.from_numpy(mx)]), torch.cat([yt, torch.from_numpy(my)])
    model = CostMapModel(CostMapConfig())
    model.set_normalization(xt.mean(0), xt.std(0, unbiased=False), min_std=args.min_std)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5,
                                                       patience=args.plateau_patience)
    loss_fn = nn.MSELoss()
    gen = torch.Generator().manual_seed(args.seed)
    best = (float('inf'), 0, {k: v.clone() for k, v in model.state_dict().items()})
    history: list[tuple[float, float, float]] = []
    for epoch in range(args.max_epochs):
        model.train()
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for s in range(0, len(xt), args.batch_size):
            b = perm[s:s + args.batch_size]
            loss = loss_fn(model(xt[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
        model.eval()
        with torch.no_grad():
            val = float(loss_fn(model(xv), yv))
        sched.step(val)
        history.append((total / len(xt), val, opt.param_groups[0]['lr']))
        if val < best[0]:
            best = (val, epoch, {k: v.clone() for k, v in model.state_dict().items()})
        if epoch % 100 == 0:
            print(f'epoch {epoch:4d}  train {total / len(xt):.5f}  val {val:.5f}  '
                  f'lr {opt.param_groups[0]["lr"]:.1e}', flush=True)
        if epoch - best[1] >= args.early_stop_patience:
            break
    model.load_state_dict(best[2])
    model.eval()

    # Metrics on the validation split (and train, for the overfitting gap).
    with torch.no_grad():
        pv = model(xv).numpy()
        pt = model(xc[train_idx]).numpy()
    tv, tt = ds.maps[val_idx], ds.maps[train_idx]
    hit, valid = within_one_cell(pv, tv)
    mean_map = np.repeat(tt.mean(0, keepdims=True), len(tv), axis=0)
    base_hit, _ = within_one_cell(mean_map, tv)
    per_sample = ((pv - tv) ** 2).mean(axis=(1, 2, 3))
    metrics: dict[str, Any] = {
        'val_mse': float(((pv - tv) ** 2).mean()),
        'train_mse': float(((pt - tt) ** 2).mean()),
        **{f'val_{k}': v for k, v in rates(hit, valid).items()},
        'val_mse_mean_map_baseline': float(((mean_map - tv) ** 2).mean()),
        'val_within_one_cell_mean_map_baseline': rates(base_hit, valid)['within_one_cell'],
        'val_regret': regret(pv, tv, valid),
        'val_regret_mean_map_baseline': regret(mean_map, tv, valid),
        'val_exact_best_cell': float(((best_cells(pv) == best_cells(tv)).all(-1) & valid).sum()
                                     / max(valid.sum(), 1)),
        'train_within_one_cell': rates(*within_one_cell(pt, tt))['within_one_cell'],
        'val_maps_scored': int(valid.sum()),
        'best_epoch': best[1], 'epochs': len(history),
    }
    print('train_costmap: ' + json.dumps(metrics), flush=True)

    failed_share = float(np.isinf(ds.costs).mean())
    minutes = f'{ds.collect_seconds / 60:.1f} min' if ds.collect_seconds else 'unknown time'
    tree_meta = [m for m in ds.meta if m['worker'] < 100]  # collect_costmaps.py workers
    agg_meta = [m for m in ds.meta if m['worker'] >= 100]  # aggregate_costmaps.py workers
    agg_text = (f' {len(agg_meta)} of them come from '
                f'{len({(m["worker"], m["tree"]) for m in agg_meta})} episodes of the '
                'single-leg baseline on flat ground (training/aggregate_costmaps.py: the '
                'states the policy visits, labelled by the same rollouts).'
                if agg_meta else '')
    trees = len({(m['worker'], m['tree']) for m in tree_meta})
    depth = max((m['depth'] for m in tree_meta), default=0)
    data = (f'{len(ds.xc)} samples (one per labelled state: x_c + four 5x5 maps from 100 '
            f'rollouts) from {ds.shards} bag shards in `{args.data}`, collected on flat '
            f'ground at 1 kHz in {minutes} of single-core collection.{agg_text} '
            f'{len(tree_meta)} from the tree search of training/collect_costmaps.py '
            f'({trees} trees, depth up to {int(depth)}, {ds.discarded} samples withdrawn by '
            f'the fall rule). {failed_share:.1%} of all rollouts failed. Split by tree or '
            f'episode: {len(train_idx)} train / {len(val_idx)} validation samples.'
            + (f' {args.data_notes}' if args.data_notes else ''))
    notes = (
        'Labels: gaitnet_training/costs.py (thesis-code weights 0.8 lin_vel_z^2, '
        '0.04 ang_vel_xy^2, '
        '4e-4 tau^2, 4e-8 qdd^2, 0.3 tracking error as time means over the 0.2 s swing + '
        '0.05 s settle; -1.5 x inscribed-circle radius, +0.7 x foot-hip distance at the end; '
        f'a failed or unfinished step = 1.0 after the {args.normalization} [0, 1] '
        'normalisation). Grid: rows = '
        'dx, columns = dy, 0.075 m pitch around the nominal foot.\n\n'
        f'Training: MSE{", train split + its left-right mirror" if args.mirror else ""}, '
        f'AdamW lr {args.lr} wd {args.weight_decay}, batch {args.batch_size}, '
        f'ReduceLROnPlateau(0.5, {args.plateau_patience}), early stopping '
        f'({args.early_stop_patience} epochs) on the validation MSE, best epoch kept; '
        f'seed {args.seed}; {time.monotonic() - t0:.0f} s on one CPU thread.\n\n'
        'within_one_cell: predicted best cell within Chebyshev distance 1 of the true best '
        'cell, over validation maps that have a best cell; the mean-map baseline predicts the '
        'mean training map for every input. regret: the true normalised cost of the '
        'predicted best cell (0 = the true best; 1 = the worst or a failed step).\n\n'
        + reproduce_text(args, bool(agg_meta)))
    save_checkpoint(args.out, model, data=data, metrics=metrics,
                    meta={'args': asdict(args), 'samples': len(ds.xc),
                          'train': len(train_idx), 'val': len(val_idx),
                          'collect_seconds': ds.collect_seconds},
                    notes=notes, commit=git_commit(REPO))
    load_costmap(args.out)  # the written file must load through the planner's loader
    if args.figures:
        fig_dir = Path(args.figures)
        fig_dir.mkdir(parents=True, exist_ok=True)
        plot_examples(fig_dir / 'costmap_examples.png', tv, pv, per_sample)
        plot_coverage(fig_dir / 'costmap_coverage.png', ds.xc)
        plot_curves(fig_dir / 'costmap_training.png', history)
    print(f'train_costmap: wrote {args.out}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
