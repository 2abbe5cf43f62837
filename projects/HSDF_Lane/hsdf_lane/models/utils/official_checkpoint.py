# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Key mapping from the official HSDF-Lane checkpoints to this project's modules.

An official training checkpoint (see ``docs/official_checkpoints.md``) is a dict with
``model_state`` (the model-plus-loss wrapper's state dict: every model key prefixed ``model.``
plus the loss buffer ``bce.pos_weight``), ``optimizer_state``, ``epoch``, ``scheduler`` and
``wandb_run_id``. :func:`split_official_checkpoint` accepts every layout the authors' own
loader does: ``model_state``, ``state_dict`` (holding official keys) or a bare state dict; the
``module.`` and ``model.`` prefixes; loss-module buffers (keys starting with ``_gauss_kernel``,
``bce.`` or ``loss.``, dropped); and the older layout of the implicit field's coordinate
embedding (``coord_embed`` with a BatchNorm, renamed as the authors' loader renames it).
:func:`convert_official_state_dict` renames every model key to ours with an ordered rule table
per architecture (``'base'``: ResNet-50 C4, ``'fpn'``: ResNet-50 + FPN), checks every shape
against the target model, and refuses to return anything unless the result covers the target
exactly (no missing and no unexpected key). The official geometry buffers are returned
separately, to be compared with ours (``official_geometry.py``) and dropped.

:func:`check_official_weights_fit` is the load-time guard of :class:`HSDFLane`: a paper-default
model cannot hold official-layout weights by construction (learned row/column p_geo tables, a
fixed rendering temperature), so loading them fails with a message naming the ``*_official``
config instead of leaving parameters silently uninitialised.
"""
import re
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from torch import Tensor, nn

#: Version of the key map; written into the converted checkpoint's ``meta``.
CONVERTER_VERSION = '1.0'
ARCHS = ('base', 'fpn')
#: Configs that hold the official layout, per architecture (the OpenLane ones).
OFFICIAL_CONFIGS = {
    'base': 'configs/hsdf_lane/hsdf-lane_r50_8xb4-24e_openlane-1000_official.py',
    'fpn': 'configs/hsdf_lane/hsdf-lane_r50-fpn_8xb4-24e_openlane-1000_official.py',
}
#: The authors' released files: (architecture, the ``*_official`` config they were trained
#: with). Both Apollo-Sim files have the base layout, like ``hsdflane.pth``.
RELEASED_FILES = {
    'hsdflane.pth': ('base', OFFICIAL_CONFIGS['base']),
    'hsdflane_fpn.pth': ('fpn', OFFICIAL_CONFIGS['fpn']),
    'hsdflane_apollo_standard.pth':
    ('base', 'configs/hsdf_lane/hsdf-lane_r50_8xb4-100e_apollo-standard_official.py'),
    'hsdflane_apollo_illus_chg.pth':
    ('base', 'configs/hsdf_lane/hsdf-lane_r50_8xb4-100e_apollo-illus-chg_official.py'),
}
#: Buffers the official model precomputes from its (hard-coded) geometry.
GEOMETRY_BUFFERS = (
    'matrix_cameraw2camera', 'xv_', 'yv_', 'z_min_anchor', 'z_max_anchor', 'base_coords',
    'x_norm', 'y_norm', 'z_all', 'k_pad_mask', '_sdf_valid_mask', 'valid_indices',
    'adaptive_tau', 'base_coords_tiled', 'coord_norm_all', 'coord_valid', '_ref_2d',
    'implicit_mlp.pos_encoder.freq_bands')
#: Entries of the model-plus-loss wrapper that belong to the losses (dropped), by key prefix:
#: the ones the authors' loader drops.
LOSS_PREFIXES = ('_gauss_kernel', 'bce.', 'loss.')
#: Older official layout of the implicit field's coordinate embedding (Linear, BatchNorm,
#: ReLU, Linear): the authors' loader renames ``coord_embed.3`` to ``coord_embed.2`` and drops
#: the BatchNorm entries of ``coord_embed.1``.
_OLD_COORD_EMBED = '.coord_embed.'
MAX_LISTED = 10

# conv / BN positions inside the official heads' nn.Sequential blocks -> our ConvModules.
_HEAD_RULES = [
    # residual blocks: module.{0,1,4,5} = conv, BN, conv, BN; downsample = 1x1 shortcut
    (r'^lane_head\.bev_up_new\.1\.', 'lane_head.lift_block.'),
    (r'^lane_head\.bev_up_new\.3\.', 'lane_head.reduce_block.'),
    (r'^lane_head_2d\.bev_up\.1\.', 'aux_head_2d.lift_block.'),
    (r'^lane_head_2d\.bev_up\.3\.', 'aux_head_2d.reduce_block.'),
    (r'^lane_head_2d\.bev_up\.5\.', 'aux_head_2d.refine_block.'),
    # neck / branches: {0,1,3,4} = conv, BN, conv, BN; 6 = output conv
    (r'^lane_head\.head\.neck_new\.', 'lane_head.branches.neck.'),
    (r'^lane_head\.head\.ms_new\.', 'lane_head.branches.branches.seg.'),
    (r'^lane_head\.head\.me_new\.', 'lane_head.branches.branches.embedding.'),
    (r'^lane_head\.head\.m_offset_new\.', 'lane_head.branches.branches.offset.'),
    (r'^lane_head_2d\.head\.neck\.', 'aux_head_2d.branches.neck.'),
    (r'^lane_head_2d\.head\.ms\.', 'aux_head_2d.branches.branches.seg.'),
    (r'^lane_head_2d\.head\.me\.', 'aux_head_2d.branches.branches.embedding.'),
]
# second pass on the renamed head keys: Sequential indices -> ConvModule / shortcut names.
_HEAD_INDEX_RULES = [
    (r'(_block\.)module\.0\.', r'\1body.0.conv.'),
    (r'(_block\.)module\.1\.', r'\1body.0.bn.'),
    (r'(_block\.)module\.4\.', r'\1body.2.conv.'),
    (r'(_block\.)module\.5\.', r'\1body.2.bn.'),
    (r'(_block\.)downsample\.', r'\1shortcut.'),
    (r'(branches\.(?:neck|branches\.\w+))\.0\.', r'\1.0.conv.'),
    (r'(branches\.(?:neck|branches\.\w+))\.1\.', r'\1.0.bn.'),
    (r'(branches\.(?:neck|branches\.\w+))\.3\.', r'\1.1.conv.'),
    (r'(branches\.(?:neck|branches\.\w+))\.4\.', r'\1.1.bn.'),
    (r'(branches\.branches\.\w+)\.6\.', r'\1.2.'),
]
_SHARED_RULES = [
    (r'^bev_smooth\.', 'view_transform.renderer.feature_smooth.'),
    (r'^height_smooth\.', 'view_transform.renderer.height_smooth.'),
    (r'^heatmap_head\.0\.', 'heatmap_head.hidden_conv.conv.'),
    (r'^heatmap_head\.1\.', 'heatmap_head.hidden_conv.bn.'),
    (r'^heatmap_head\.3\.', 'heatmap_head.heatmap_conv.'),
    (r'^lane_semantic_vector$', 'lspe.semantic_vector'),
    # PositionEmbeddingLearned: 'col_embed' has one entry per BEV row, 'row_embed' per column.
    (r'^pe\.0\.col_embed\.', 'lspe.row_embedding.'),
    (r'^pe\.0\.row_embed\.', 'lspe.column_embedding.'),
    (r'^query_embeds\.0\.', 'transformer.query_embedding.'),
    (r'^el\.(\d+)\.ffn\.linear1\.', r'transformer.layers.\1.ffn.layers.0.0.'),
    (r'^el\.(\d+)\.ffn\.linear2\.', r'transformer.layers.\1.ffn.layers.1.'),
    (r'^el\.(\d+)\.', r'transformer.layers.\1.'),
    (r'^implicit_mlp\.', 'view_transform.field.'),
]
_BACKBONE_RULES = {
    # nn.Sequential(*resnet50.children()[:-3]): 0 conv1, 1 bn1, 4-6 layer1-3
    'base': [(r'^bb\.0\.', 'backbone.conv1.'), (r'^bb\.1\.', 'backbone.bn1.'),
             (r'^bb\.4\.', 'backbone.layer1.'), (r'^bb\.5\.', 'backbone.layer2.'),
             (r'^bb\.6\.', 'backbone.layer3.')],
    'fpn': [(r'^stem\.0\.', 'backbone.conv1.'), (r'^stem\.1\.', 'backbone.bn1.'),
            (r'^(layer[1-4])\.', r'backbone.\1.'),
            (r'^fpn\.inner_blocks\.(\d+)\.', r'neck.lateral_convs.\1.conv.'),
            (r'^fpn\.layer_blocks\.(\d+)\.', r'neck.fpn_convs.\1.conv.')],
}
#: Keys that tell the architecture apart.
_ARCH_SIGNATURES = {'base': 'bb.0.weight', 'fpn': 'fpn.inner_blocks.0.weight'}


class OfficialCheckpointError(ValueError):
    """The input is not an official HSDF-Lane checkpoint of the expected architecture."""


def _listed(items: Sequence[str]) -> str:
    head = ', '.join(items[:MAX_LISTED])
    more = f' (+{len(items) - MAX_LISTED} more)' if len(items) > MAX_LISTED else ''
    return head + more


def mmengine_checkpoint_message(source: str, converted: bool = False) -> str:
    """The refusal for an mmengine checkpoint given to the official-checkpoint converter."""
    what = ('already converted by tools/model_converters/convert_official_hsdf_lane.py'
            if converted else 'saved by mmengine: trained with this project or converted')
    return (f'{source}: an mmengine checkpoint ("state_dict" + "meta", {what}), not one of '
            f'the authors\' files, so there is nothing to convert. Use it as it is: '
            f'python tools/test.py CONFIG {source}, or tools/train.py CONFIG --cfg-options '
            f'load_from={source} (converted official weights go with their *_official config). '
            f'Convert only the files the authors released (docs/official_checkpoints.md).')


def _strip_prefixes(key: str) -> str:
    """The key without the ``module.`` then ``model.`` prefix (as the authors' loader)."""
    for prefix in ('module.', 'model.'):
        if key.startswith(prefix):
            key = key[len(prefix):]
    return key


def split_official_checkpoint(checkpoint: object,
                              source: str = 'checkpoint') -> Tuple[Dict[str, Tensor], List[str]]:
    """The official model keys (prefixes stripped) and the dropped entries.

    Args:
        checkpoint (object): what ``torch.load`` returned for an official file: a dict with
            ``model_state`` (training checkpoint) or ``state_dict`` holding official keys, or a
            bare official state dict. Keys may carry ``module.`` and/or ``model.``.
        source (str): file name for error messages.

    Returns:
        tuple[dict[str, Tensor], list[str]]: the model state dict with plain official keys
        (geometry buffers included) and the names of the dropped entries (top-level entries
        such as ``optimizer_state``, and every loss buffer: keys starting with one of
        :data:`LOSS_PREFIXES`).

    Raises:
        OfficialCheckpointError: not a dict, an empty or non-tensor state dict, two keys that
        are the same once the prefixes are stripped, or an mmengine checkpoint (``state_dict``
        with this project's keys).
    """
    if not isinstance(checkpoint, Mapping):
        raise OfficialCheckpointError(f'{source}: expected a dict, got {type(checkpoint)}')
    container = next((name for name in ('model_state', 'state_dict') if name in checkpoint), None)
    state, label, dropped = checkpoint, 'checkpoint', []
    if container is not None:
        state, label = checkpoint[container], container
        dropped = [f'checkpoint[{key!r}]' for key in checkpoint if key != container]
    if container == 'state_dict' and not (isinstance(state, Mapping) and any(
            _strip_prefixes(str(key)) in _ARCH_SIGNATURES.values() for key in state)):
        raise OfficialCheckpointError(mmengine_checkpoint_message(
            source, converted='converter' in (checkpoint.get('meta') or {})))
    if not isinstance(state, Mapping) or not state:
        raise OfficialCheckpointError(f'{source}: {label} is not a non-empty dict')
    plain, origin = {}, {}
    for key, value in state.items():
        name = _strip_prefixes(str(key))
        if name.startswith(LOSS_PREFIXES):
            dropped.append(f'{label}[{key!r}] (loss buffer)')
            continue
        if not isinstance(value, Tensor):
            raise OfficialCheckpointError(f'{source}: {label}[{key!r}] is a '
                                          f'{type(value).__name__}, not a tensor')
        if name in plain:
            raise OfficialCheckpointError(f'{source}: {label}[{origin[name]!r}] and '
                                          f'{label}[{key!r}] are the same key {name!r}')
        plain[name], origin[name] = value, key
    return plain, dropped


def remap_older_layout(official: Mapping[str, Tensor]) -> Tuple[Dict[str, Tensor], List[str]]:
    """The authors' loader's remap of the older ``coord_embed`` layout.

    ``*.coord_embed.3.*`` becomes ``*.coord_embed.2.*``; the BatchNorm entries of
    ``*.coord_embed.1`` (running statistics, and its weight/bias where running statistics are
    present) are dropped.

    Args:
        official (Mapping[str, Tensor]): plain official keys.

    Returns:
        tuple[dict[str, Tensor], list[str]]: the remapped state dict (same order) and the
        original names of every older-layout key (renamed or dropped).
    """
    remapped, older = {}, []
    for key, value in official.items():
        part = f'{_OLD_COORD_EMBED}1.'
        batch_norm = part in key and (
            key.endswith(('running_mean', 'running_var', 'num_batches_tracked'))
            or (key.endswith(('.weight', '.bias'))
                and f'{key.rsplit(part, 1)[0]}{part}running_mean' in official))
        if batch_norm:
            older.append(key)
            continue
        if f'{_OLD_COORD_EMBED}3.' in key:
            older.append(key)
            key = key.replace(f'{_OLD_COORD_EMBED}3.', f'{_OLD_COORD_EMBED}2.')
        remapped[key] = value
    return remapped, older


def detect_official_arch(keys: Sequence[str], source: str = 'checkpoint') -> str:
    """``'base'`` or ``'fpn'`` from the backbone keys of an official state dict."""
    found = [arch for arch, key in _ARCH_SIGNATURES.items() if key in keys]
    if len(found) != 1:
        sample = _listed(sorted(keys)) if keys else 'no keys'
        raise OfficialCheckpointError(
            f'{source}: cannot tell the official architecture: expected exactly one of '
            f'{sorted(_ARCH_SIGNATURES.values())} among the keys, found {found or "none"}; '
            f'first keys: {sample}')
    return found[0]


def map_official_key(key: str, arch: str) -> Optional[str]:
    """Our state-dict key for an official model key (None when no rule matches).

    Args:
        key (str): official key without the ``model.`` prefix (e.g. ``el.0.norm1.weight``).
        arch (str): ``'base'`` or ``'fpn'``.

    Returns:
        str | None: e.g. ``transformer.layers.0.norm1.weight``.
    """
    if arch not in ARCHS:
        raise ValueError(f'arch must be one of {ARCHS}, got {arch!r}')
    for pattern, replacement in _BACKBONE_RULES[arch] + _HEAD_RULES + _SHARED_RULES:
        if re.match(pattern, key):
            name = re.sub(pattern, replacement, key, count=1)
            if name.startswith(('lane_head.', 'aux_head_2d.')):
                for index_pattern, index_replacement in _HEAD_INDEX_RULES:
                    name = re.sub(index_pattern, index_replacement, name, count=1)
            return name
    return None


def convert_official_state_dict(
        official: Mapping[str, Tensor], target: Mapping[str, Tensor], arch: str,
        source: str = 'checkpoint') -> Tuple[Dict[str, Tensor], Dict[str, Tensor], dict]:
    """Rename and check every official model key against the target model's state dict.

    Args:
        official (Mapping[str, Tensor]): plain official keys (from
            :func:`split_official_checkpoint`), geometry buffers included.
        target (Mapping[str, Tensor]): our model's ``state_dict()`` (names and shapes).
        arch (str): ``'base'`` or ``'fpn'``.
        source (str): file name for error messages.

    Returns:
        tuple: ``state_dict`` (our keys, in the target's order), ``geometry`` (the official
        geometry buffers, to compare and drop) and ``stats`` (counts of keys kept under the
        same name and renamed, and the geometry buffers found). Every official tensor has our
        layout (the shapes are checked key by key), so none is transposed or reshaped.

    Raises:
        OfficialCheckpointError: listing the first offending keys when an official key has no
        rule, maps to a key our model lacks, has the wrong shape, or when our model has keys
        the checkpoint does not provide; naming the keys of the older ``coord_embed`` layout
        (:func:`remap_older_layout`) when our model has no module for them. Nothing is returned
        in that case.
    """
    coord_embed_keys = [key for key in official if _OLD_COORD_EMBED in key]
    official, _ = remap_older_layout(official)
    converted, geometry = {}, {}
    problems, unmapped_older, counts = [], [], dict(same_name=0, renamed=0)
    for key, value in official.items():
        if key in GEOMETRY_BUFFERS:
            geometry[key] = value
            continue
        name = map_official_key(key, arch)
        if _OLD_COORD_EMBED in key and name not in target:
            unmapped_older.append(key)
            continue
        if name is None:
            problems.append(f'{key} (no rule)')
            continue
        if name not in target:
            problems.append(f'{key} -> {name} (not in our model)')
            continue
        if name in converted:
            problems.append(f'{key} -> {name} (two official keys map here)')
            continue
        expected = tuple(target[name].shape)
        if tuple(value.shape) != expected:
            problems.append(f'{key} {tuple(value.shape)} -> {name} {expected} (shape)')
            continue
        counts['same_name' if name == key else 'renamed'] += 1
        converted[name] = value.to(target[name].dtype).clone()
    if unmapped_older:
        raise OfficialCheckpointError(
            f'{source}: {len(coord_embed_keys)} key(s) of an older official layout, the implicit '
            f'field\'s coordinate embedding "coord_embed" with a BatchNorm: '
            f'{_listed(coord_embed_keys)}. The '
            f'authors\' loader renames coord_embed.3 to coord_embed.2 and drops the BatchNorm, '
            f'but neither the released official model nor this project\'s model has a '
            f'coord_embed module (their loader, non-strict, leaves these weights unused), so '
            f'the file is not converted')
    if problems:
        raise OfficialCheckpointError(
            f'{source}: not an official {arch!r} HSDF-Lane checkpoint, {len(problems)} '
            f'offending key(s): {_listed(problems)}')
    missing = [name for name in target if name not in converted]
    if missing:
        raise OfficialCheckpointError(
            f'{source}: the official {arch!r} checkpoint does not provide {len(missing)} key(s) '
            f'of our model: {_listed(missing)}')
    absent = [key for key in GEOMETRY_BUFFERS if key not in geometry]
    stats = dict(counts, geometry_buffers=len(geometry), geometry_missing=absent)
    return {name: converted[name] for name in target}, geometry, stats


def check_official_weights_fit(model: nn.Module, state_dict: Mapping[str, Tensor],
                               prefix: str = '') -> None:
    """Refuse official-layout weights in a model that cannot hold them by construction.

    Official-layout weights (converted official checkpoints, or trained with a ``*_official``
    config) have the learned row/column p_geo tables of LSPE and no rendering temperature
    parameter. A model with ``LSPE.geo_encoding='height'`` or ``HSDFRenderer.learnable_tau=True``
    (the paper defaults) would load them with those parameters missing.

    Args:
        model (nn.Module): an :class:`HSDFLane`.
        state_dict (Mapping[str, Tensor]): the state dict being loaded.
        prefix (str): the model's prefix inside ``state_dict``.

    Raises:
        RuntimeError: naming the differences and the ``*_official`` config to use.
    """
    if (f'{prefix}lspe.column_embedding.weight' not in state_dict
            or f'{prefix}view_transform.renderer.tau0' in state_dict):
        return
    problems = []
    lspe = getattr(model, 'lspe', None)
    if lspe is not None and not hasattr(lspe, 'column_embedding'):
        problems.append(f'LSPE.geo_encoding={getattr(lspe, "geo_encoding", None)!r} (the '
                        f'checkpoint has the learned row/column tables, geo_encoding="learned")')
    renderer = getattr(getattr(model, 'view_transform', None), 'renderer', None)
    if isinstance(getattr(renderer, 'tau0', None), nn.Parameter):
        problems.append('HSDFRenderer.learnable_tau=True (the checkpoint has a fixed '
                        'temperature, learnable_tau=False)')
    if problems:
        arch = 'fpn' if getattr(model, 'neck', None) is not None else 'base'
        raise RuntimeError(
            'This checkpoint has the official code\'s layout (converted official weights or a '
            'model trained with a *_official config), which this model cannot hold: '
            + '; '.join(problems) + f'. Use {OFFICIAL_CONFIGS[arch]} (or apply '
            'configs/_base_/models/hsdf-lane_official-switches.py); see '
            'docs/official_checkpoints.md.')


def official_switch_differences(model_cfg: Mapping, switches: Mapping,
                                path: str = 'model') -> List[str]:
    """Leaves of the official switches that a model config sets differently.

    Args:
        model_cfg (Mapping): the ``model`` dict of a config.
        switches (Mapping): ``official_switches`` of
            ``configs/_base_/models/hsdf-lane_official-switches.py``.
        path (str): dotted path of ``model_cfg`` for the messages.

    Returns:
        list[str]: e.g. ``["model.lspe.geo_encoding='height' (official 'learned')"]``.
    """
    differences = []
    for key, official in switches.items():
        value = model_cfg.get(key) if isinstance(model_cfg, Mapping) else None
        if isinstance(official, Mapping):
            differences += official_switch_differences(value or {}, official, f'{path}.{key}')
        elif value != official:
            differences.append(f'{path}.{key}={value!r} (official {official!r})')
    return differences
