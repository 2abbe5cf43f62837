# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Convert an official HSDF-Lane checkpoint into an mmengine checkpoint of this project.

Examples:
    python tools/model_converters/convert_official_hsdf_lane.py hsdflane.pth hsdf-lane_r50.pth
    python tools/model_converters/convert_official_hsdf_lane.py fpn_best.pth out.pth --arch fpn
    python tools/model_converters/convert_official_hsdf_lane.py hsdflane_apollo_standard.pth \
        hsdf-lane_r50_apollo-standard_official.pth

The architecture is detected from the keys unless ``--arch`` is given. The target model is built
from the ``*_official`` config of the released file's name (``hsdflane_apollo_standard.pth``,
``hsdflane_apollo_illus_chg.pth``: the Apollo-Sim configs), else of the architecture (OpenLane);
``--config`` names another one that keeps the official switches. Every layout the authors'
loader reads is accepted (``model_state`` / ``state_dict`` / bare, ``module.`` and ``model.``
prefixes, loss buffers dropped); an mmengine checkpoint is recognised before it is unpickled
and refused with what to do instead. Every official key is renamed to ours and checked against
the model's
state dict, the 18 official geometry buffers are compared with the config's geometry and
dropped, and the loss buffer and the optimizer/scheduler entries are dropped and reported. The
output holds ``state_dict`` and ``meta`` (source file, architecture, converter version) and loads
into the config with no missing and no unexpected keys (``docs/official_checkpoints.md``).

torch, mmengine and the plugin are imported by the functions that use them, so ``--help``
answers at once.
"""
import argparse
import hashlib
import os.path as osp
import pickletools
import sys
import time
import zipfile
from typing import Optional, Set

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))

SWITCHES_FILE = 'configs/_base_/models/hsdf-lane_official-switches.py'


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Convert an official HSDF-Lane checkpoint')
    parser.add_argument('src', help='official checkpoint (.pth written by the official training)')
    parser.add_argument('dst', help='output mmengine checkpoint')
    parser.add_argument('--arch', help='official architecture, base or fpn (default: detect '
                        'from the keys)')
    parser.add_argument('--config', help='target config (default: the *_official config of '
                        'the released file\'s name, else the architecture\'s OpenLane one); it '
                        'must keep the official switches')
    parser.add_argument('--trust-checkpoint', action='store_true',
                        help='load the source with weights_only=False if it holds more than '
                        'tensors and plain containers (executes code stored in the file: only '
                        'for files you trust)')
    args = parser.parse_args(argv)
    if args.arch is not None:  # checked here: the list lives in the plugin, which needs torch
        from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import ARCHS
        if args.arch not in ARCHS:
            parser.error(f'argument --arch: invalid choice: {args.arch!r} (choose from '
                         + ', '.join(map(repr, ARCHS)) + ')')
    return args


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
    import torch

    from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
        OfficialCheckpointError, mmengine_checkpoint_message)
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
    from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
        OFFICIAL_CONFIGS, RELEASED_FILES)
    released = RELEASED_FILES.get(osp.basename(src))
    if released is not None and released[0] == arch:
        return osp.join(REPO_ROOT, released[1])
    return osp.join(REPO_ROOT, OFFICIAL_CONFIGS[arch])


def build_target(config_path: str):
    """The target config and model (official switches enforced)."""
    from mmengine.config import Config
    from mmengine.registry import init_default_scope

    import projects.HSDF_Lane.hsdf_lane  # noqa: F401  (registers the modules)
    from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
        OfficialCheckpointError, official_switch_differences)
    from projects.HSDF_Lane.hsdf_lane.registry import MODELS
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
    digest = hashlib.sha256()
    with open(path, 'rb') as handle:
        for block in iter(lambda: handle.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def convert(src: str, dst: str, arch: str = None, config: str = None,
            trust: bool = False) -> dict:
    """Convert ``src`` into ``dst``; return the report printed by :func:`main`."""
    from mmengine.runner.checkpoint import save_checkpoint

    from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
        CONVERTER_VERSION, OfficialCheckpointError, convert_official_state_dict,
        detect_official_arch, split_official_checkpoint)
    from projects.HSDF_Lane.hsdf_lane.models.utils.official_geometry import (
        compare_geometry_buffers, official_geometry_buffers)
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
                converter='tools/model_converters/convert_official_hsdf_lane.py',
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


def report(result: dict, dst: str) -> None:
    """Print the mapping statistics and the timings."""
    from mmengine.logging import print_log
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
    from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
        OFFICIAL_CONFIGS, RELEASED_FILES)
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


def main(argv=None) -> None:
    args = parse_args(argv)
    from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import \
        OfficialCheckpointError
    try:
        result = convert(args.src, args.dst, args.arch, args.config, args.trust_checkpoint)
    except (OfficialCheckpointError, ValueError, RuntimeError, FileNotFoundError) as error:
        sys.exit(f'error: {error}')
    report(result, args.dst)


if __name__ == '__main__':
    main()
