"""Checkpoints of the planner's networks: state dict + config dict + a markdown model card.

A checkpoint file (torch.save, loadable with weights_only=True) holds
    {'format': 'gaitnet-checkpoint', 'version': 1, 'kind': 'costmap' | 'gaitnet',
     'config': the architecture config dict (normalisation lives in the state dict buffers),
     'meta': free-form plain data (training run, data set, metrics), 'state_dict': ...}
and `<name>.md` beside it is the model card (data, config, commit, metrics).

Loading validates everything and raises CheckpointError naming the file: missing, corrupt,
wrong format or kind, bad config, missing/unexpected keys, mismatched tensor shapes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
import subprocess
from typing import Any

import torch
from torch import nn

from gaitnet_planner.networks import CostMapConfig, CostMapModel, GaitNetActorCritic, GaitNetConfig
from gaitnet_planner.registry import COSTMAP_CHECKPOINT, POLICIES
from gaitnet_planner.registry import KIND_GAITNET as REGISTRY_GAITNET

FORMAT = 'gaitnet-checkpoint'
VERSION = 1
KIND_COSTMAP = 'costmap'
KIND_GAITNET = 'gaitnet'
PACKAGE = 'gaitnet_planner'

# Default checkpoint file per model, inside the package's models/ directory: the cost-map
# net and each GaitNet policy of the registry.
DEFAULT_MODEL_FILES: dict[str, str] = {
    'costmap': COSTMAP_CHECKPOINT,
    **{e.name: e.checkpoint for e in POLICIES.values() if e.kind == REGISTRY_GAITNET},
}


class CheckpointError(RuntimeError):
    """A checkpoint could not be used; the message names the file and what is wrong."""


def model_dirs() -> list[Path]:
    """Where shipped checkpoints are looked up: the installed share dir, then the source."""
    dirs: list[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory(PACKAGE)) / 'models')
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    dirs.append(Path(__file__).resolve().parent.parent / 'models')
    return dirs


def file_digest(path: Path | str) -> str:
    """sha256 hex digest of a file: checkpoints name the cost-map net they were trained with
    by (a prefix of) it, and evaluation runs record the checkpoints they ran."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def find_model(digest: str, pattern: str = '*.pt') -> Path | None:
    """The first file of model_dirs() matching `pattern` whose sha256 starts with `digest`.

    Entries that are not files (e.g. a stale install link to a removed model) are skipped.
    """
    for directory in model_dirs():
        for candidate in sorted(directory.glob(pattern)):
            if candidate.is_file() and file_digest(candidate).startswith(digest):
                return candidate
    return None


def default_model_path(name: str) -> Path:
    """Path of a default checkpoint ('costmap', 'gaitnet', 'gaitnet_cost_ablated', ...).

    The first model directory holding the file wins; when none does, the source-tree path
    is returned so that loading it reports a clear missing-file error.
    """
    if name not in DEFAULT_MODEL_FILES:
        raise ValueError(f'unknown model {name!r}; known: {sorted(DEFAULT_MODEL_FILES)}')
    dirs = model_dirs()
    for d in dirs:
        if (d / DEFAULT_MODEL_FILES[name]).is_file():
            return d / DEFAULT_MODEL_FILES[name]
    return dirs[-1] / DEFAULT_MODEL_FILES[name]


def card_path(path: Path | str) -> Path:
    return Path(path).with_suffix('.md')


def git_commit(repo: Path | None = None) -> str:
    """The current git commit of `repo` (default: this file's repository), or 'unknown'."""
    cwd = repo or Path(__file__).resolve().parent
    try:
        out = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=cwd, capture_output=True,
                             text=True, timeout=5, check=True)
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                               cwd=cwd, capture_output=True, text=True, timeout=5)
        return out.stdout.strip() + ('-dirty' if dirty.stdout.strip() else '')
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def model_card(kind: str, config: dict[str, Any], data: str, metrics: dict[str, Any],
               commit: str, notes: str = '',
               normalization: dict[str, list[float]] | None = None) -> str:
    """Markdown model card text."""
    lines = [f'# Model card: {kind}', '', '## Data', '', data or 'not stated', '',
             '## Config', '', '```json', json.dumps(config, indent=2, sort_keys=True), '```']
    if normalization:
        lines += ['', '## Input normalisation', '']
        lines += [f'- {k}: ' + ', '.join(f'{x:.4g}' for x in v)
                  for k, v in normalization.items()]
    lines += ['', '## Commit', '', f'`{commit}`', '', '## Metrics', '']
    if metrics:
        lines += ['| metric | value |', '| --- | --- |']
        lines += [f'| {k} | {v} |' for k, v in metrics.items()]
    else:
        lines.append('none recorded')
    if notes:
        lines += ['', '## Notes', '', notes]
    return '\n'.join(lines) + '\n'


def _plain(value: Any) -> Any:
    """Plain python data (what weights_only loading accepts): numpy/torch values and tuples
    converted, anything else unknown turned into its string form."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, 'tolist'):  # numpy scalars and arrays, tensors
        return _plain(value.tolist())
    return str(value)


def _kind_of(model: nn.Module) -> tuple[str, dict[str, Any]]:
    if isinstance(model, CostMapModel):
        return KIND_COSTMAP, model.cfg.to_dict()
    if isinstance(model, GaitNetActorCritic):
        return KIND_GAITNET, model.cfg.to_dict()
    raise TypeError(f'cannot checkpoint a {type(model).__name__}')


def save_checkpoint(path: Path | str, model: CostMapModel | GaitNetActorCritic, *,
                    data: str = '', metrics: dict[str, Any] | None = None,
                    meta: dict[str, Any] | None = None, notes: str = '',
                    commit: str | None = None) -> Path:
    """Write the checkpoint and its model card; returns the checkpoint path.

    data: what it was trained on (text); metrics: evaluation numbers; meta: extra plain
    data stored in the file (e.g. training arguments); commit defaults to git_commit().
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    kind, config = _kind_of(model)
    metrics = _plain(dict(metrics or {}))
    normalization = {k: _plain(v) for k, v in model.state_dict().items()
                     if k.endswith(('_mean', '_std'))}
    payload = {
        'format': FORMAT, 'version': VERSION, 'kind': kind, 'config': config,
        'meta': _plain({'data': data, 'metrics': metrics, 'normalization': normalization,
                        **(meta or {})}),
        'state_dict': {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
    }
    tmp = path.with_name(path.name + '.tmp')
    torch.save(payload, tmp)
    tmp.replace(path)
    commit = commit if commit is not None else git_commit()
    card_path(path).write_text(model_card(kind, config, data, metrics, commit, notes,
                                          normalization))
    return path


def read_checkpoint(path: Path | str, kind: str) -> dict[str, Any]:
    """Read and check the payload of a checkpoint file of the given kind."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'{path}: no such checkpoint file (train one with the '
                              f'training scripts or pass an explicit path)')
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise CheckpointError(f'{path}: corrupt or unreadable checkpoint ({exc})') from exc
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'{path}: not a {FORMAT} file')
    if payload.get('version') != VERSION:
        raise CheckpointError(f'{path}: format version {payload.get("version")}, '
                              f'expected {VERSION}')
    if payload.get('kind') != kind:
        raise CheckpointError(f'{path}: checkpoint kind {payload.get("kind")!r}, '
                              f'expected {kind!r}')
    for key, typ in (('config', dict), ('state_dict', dict)):
        if not isinstance(payload.get(key), typ):
            raise CheckpointError(f'{path}: missing or malformed {key!r}')
    return payload


def _load_state(path: Path, model: nn.Module, state: dict[str, Any]) -> None:
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    problems = []
    if missing:
        problems.append(f'missing keys {missing}')
    if unexpected:
        problems.append(f'unexpected keys {unexpected}')
    for k in sorted(set(expected) & set(state)):
        found = state[k]
        if not isinstance(found, torch.Tensor):
            problems.append(f'{k}: not a tensor')
        elif tuple(found.shape) != tuple(expected[k].shape):
            problems.append(f'{k}: expected shape {tuple(expected[k].shape)}, '
                            f'found {tuple(found.shape)}')
    if problems:
        raise CheckpointError(f'{path}: state dict does not match the config: '
                              + '; '.join(problems))
    model.load_state_dict(state)


def load_costmap(path: Path | str | None = None) -> CostMapModel:
    """Load a CostMapModel (eval mode); path None = the default costmap.pt."""
    path = Path(path) if path else default_model_path('costmap')
    payload = read_checkpoint(path, KIND_COSTMAP)
    try:
        model = CostMapModel(CostMapConfig.from_dict(payload['config']))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f'{path}: bad cost-map config ({exc})') from exc
    _load_state(path, model, payload['state_dict'])
    return model.eval()


def load_gaitnet(path: Path | str | None = None) -> GaitNetActorCritic:
    """Load a GaitNetActorCritic (eval mode); path None = the default gaitnet.pt."""
    path = Path(path) if path else default_model_path('gaitnet')
    payload = read_checkpoint(path, KIND_GAITNET)
    try:
        model = GaitNetActorCritic(GaitNetConfig.from_dict(payload['config']))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f'{path}: bad GaitNet config ({exc})') from exc
    _load_state(path, model, payload['state_dict'])
    return model.eval()


def checkpoint_meta(path: Path | str) -> dict[str, Any]:
    """The 'meta' dict of a checkpoint of any kind (data, metrics, training arguments)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'{path}: no such checkpoint file')
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:
        raise CheckpointError(f'{path}: corrupt or unreadable checkpoint ({exc})') from exc
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'{path}: not a {FORMAT} file')
    return dict(payload.get('meta') or {})
