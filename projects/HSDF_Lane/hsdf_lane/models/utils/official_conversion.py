# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Converting an official HSDF-Lane checkpoint file into an mmengine checkpoint of this project.

``tools/model_converters/convert_official_hsdf_lane.py`` is the command line. :func:`convert`
reads the source (:func:`load_source`: tensors and plain containers only unless trusted; an
mmengine checkpoint is recognised from its pickle's strings before it is unpickled and refused),
builds the target model from the ``*_official`` config of the released file's name or of the
architecture (:func:`default_config`, :func:`build_target`: the config must keep the official
switches), renames and checks every key (``official_checkpoint.py``), compares the official
geometry buffers with the config's (``official_geometry.py``) and saves ``state_dict`` and
``meta``. :func:`print_report` logs what was mapped and dropped and the timings
(``docs/official_checkpoints.md``).
"""
import hashlib
import os.path as osp
import pickletools
import time
import zipfile
from typing import Optional, Set, Tuple

import torch
from mmengine.config import Config
from mmengine.logging import print_log
from mmengine.registry import init_default_scope
from mmengine.runner.checkpoint import save_checkpoint
from torch import nn

from ...registry import MODELS
from .official_checkpoint import (ARCHS, CONVERTER_VERSION, OFFICIAL_CONFIGS, RELEASED_FILES,
                                  OfficialCheckpointError, convert_official_state_dict,
                                  detect_official_arch, mmengine_checkpoint_message,
                                  official_switch_differences, split_official_checkpoint)
from .official_geometry import compare_geometry_buffers, official_geometry_buffers

__all__ = ['ARCHS', 'OfficialCheckpointError', 'build_target', 'convert', 'default_config',
           'load_source', 'pickled_strings', 'print_report']

#: The repository (the configs are named relative to it).
REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.dirname(osp.dirname(osp.dirname(
    osp.abspath(__file__)))))))
SWITCHES_FILE = 'configs/_base_/models/hsdf-lane_official-switches.py'
#: Written into ``meta['converter']`` (an mmengine checkpoint naming it is refused as a source).
CONVERTER = 'tools/model_converters/convert_official_hsdf_lane.py'


def pickled_strings(path: str) -> Optional[Set[str]]:
    """Every string constant of a torch zip checkpoint's pickle, read without unpickling.

    Returns None for a file that is not a torch zip checkpoint (the legacy format).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            name = next((item for item in archive.namelist()
                         if item.count('/') == 1 and item.endswith('/data.pkl')), None)
            data = archive.read(name) if name else None
    except (zipfile.BadZipFile, OSError):
        return None
    if data is None:
        return None
    strings = set()
    try:
        for opcode, argument, _ in pickletools.genops(data):
            if isinstance(argument, str) and 'UNICODE' in opcode.name:
                strings.add(argument)
    except ValueError:  # truncated or not a pickle: torch.load gives the error
        return None
    return strings


def load_source(path: str, trust: bool) -> dict:
    """``torch.load`` on the CPU, tensors and plain containers only unless ``trust``.

    An mmengine checkpoint ("state_dict" and "meta" at the top, no "model_state") is refused
    before it is unpickled: weights_only cannot read the training state mmengine saves.
    """
    if not osp.isfile(path):
        raise FileNotFoundError(f'official checkpoint not found: {path}')
    strings = pickled_strings(path) or set()
    official_keys = any(text.endswith(('bb.0.weight', 'fpn.inner_blocks.0.weight'))
                        for text in strings)
    if {'state_dict', 'meta'} <= strings and 'model_state' not in strings and not official_keys:
        raise OfficialCheckpointError(mmengine_checkpoint_message(
            path, converted=any('convert_official_hsdf_lane' in text for text in strings)))
    try:
        return torch.load(path, map_location='cpu', weights_only=not trust)
    except Exception as error:  # the unpickler's error types vary across torch versions
        if trust:
            raise
        raise RuntimeError(f'{path}: cannot be read with weights_only=True ({error}); pass '
                           f'--trust-checkpoint if you trust the file') from error


def default_config(src: str, arch: str) -> str:
    """The ``*_official`` config of a released file's name, else of the architecture."""
    released = RELEASED_FILES.get(osp.basename(src))
    if released is not None and released[0] == arch:
        return osp.join(REPO_ROOT, released[1])
    return osp.join(REPO_ROOT, OFFICIAL_CONFIGS[arch])


def build_target(config_path: str) -> Tuple[Config, nn.Module]:
    """The target config and model (official switches enforced)."""
    cfg = Config.fromfile(config_path)
    switches = Config.fromfile(osp.join(REPO_ROOT, SWITCHES_FILE)).official_switches
    differences = official_switch_differences(cfg.model, switches)
    if differences:
        raise OfficialCheckpointError(
            f'{config_path} does not keep the official switches ({SWITCHES_FILE}), so it cannot '
            f'hold official weights: {"; ".join(differences)}')
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    return cfg, MODELS.build(cfg.model)


def sha256(path: str) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, 'rb') as handle:
        for block in iter(lambda: handle.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def convert(src: str, dst: str, arch: Optional[str] = None, config: Optional[str] = None,
            trust: bool = False) -> dict:
    """Convert ``src`` into ``dst``; return the report :func:`print_report` prints.

    Args:
        src (str): official checkpoint.
        dst (str): output mmengine checkpoint.
        arch (str, optional): ``'base'`` or ``'fpn'``; must match the keys (default: detected).
        config (str, optional): target config (default: :func:`default_config`).
        trust (bool): unpickle more than tensors and plain containers.

    Returns:
        dict: ``meta`` (as saved), ``stats`` (of the key mapping), ``official_keys``,
        ``converted_keys``, ``geometry_diff`` (buffer -> max difference), ``dropped`` and
        ``timings`` (seconds per step).
    """
    timings, start = {}, time.perf_counter()
    checkpoint = load_source(src, trust)
    official, dropped = split_official_checkpoint(checkpoint, source=src)
    detected = detect_official_arch(list(official), source=src)
    if arch is not None and arch != detected:
        raise OfficialCheckpointError(f'{src}: --arch {arch} given, but the keys are those of '
                                      f'the official {detected!r} model')
    timings['load'] = time.perf_counter() - start
    config = config or default_config(src, detected)
    _, model = build_target(config)
    timings['build_model'] = time.perf_counter() - start - timings['load']
    mapped_at = time.perf_counter()
    state_dict, geometry, stats = convert_official_state_dict(official, model.state_dict(),
                                                              detected, source=src)
    geometry_diff = compare_geometry_buffers(geometry, official_geometry_buffers(model), src)
    timings['map'] = time.perf_counter() - mapped_at
    meta = dict(source=osp.basename(src), source_sha256=sha256(src), arch=detected,
                config=osp.relpath(osp.abspath(config), REPO_ROOT),
                converter=CONVERTER,
                converter_version=CONVERTER_VERSION,
                source_epoch=checkpoint.get('epoch') if isinstance(checkpoint, dict) else None,
                dropped=sorted(geometry) + dropped)
    saved_at = time.perf_counter()
    save_checkpoint(dict(meta=meta, state_dict=state_dict), dst)
    timings['save'] = time.perf_counter() - saved_at
    timings['total'] = time.perf_counter() - start
    return dict(meta=meta, stats=stats, official_keys=len(official),
                converted_keys=len(state_dict), geometry_diff=geometry_diff, dropped=dropped,
                timings=timings)


def print_report(result: dict, dst: str) -> None:
    """Log the mapping statistics and the timings of :func:`convert`'s ``result``."""
    stats, meta = result['stats'], result['meta']
    one_to_one = stats['same_name'] + stats['renamed']
    max_diff = max(result['geometry_diff'].values(), default=0.0)
    lines = [
        f'official {meta["arch"]!r} checkpoint {meta["source"]}: {result["official_keys"]} '
        f'model keys',
        f'  mapped 1:1 (same shape): {one_to_one} (renamed {stats["renamed"]}, same name '
        f'{stats["same_name"]})',
        '  reshaped / transposed:   0 (every official tensor has our layout)',
        f'  dropped:                 {stats["geometry_buffers"]} geometry buffers (equal to '
        f'the config\'s geometry, max difference {max_diff:.2g})',
    ]
    if stats['geometry_missing']:
        lines.append(f'  geometry buffers absent (not compared): {stats["geometry_missing"]}')
    lines += [f'  dropped:                 {entry}' for entry in result['dropped']]
    if meta['source'] not in RELEASED_FILES and meta['config'] == OFFICIAL_CONFIGS['base']:
        lines.append('  (the Apollo-Sim files have this layout too: their configs are '
                     'configs/hsdf_lane/hsdf-lane_r50_8xb4-100e_apollo-*_official.py, --config)')
    timings = result['timings']
    lines += [
        f'wrote {dst}: {result["converted_keys"]} keys for {meta["config"]}',
        'time: ' + ', '.join(f'{name} {seconds:.2f} s' for name, seconds in timings.items()),
    ]
    for line in lines:
        print_log(line, logger='current')
