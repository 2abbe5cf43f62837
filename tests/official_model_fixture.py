# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Official-layout checkpoints rebuilt from the recipe of ``tests/data/official_model``.

The official model's state dict is regenerated key by key from its listing (seeded uniform
values, see the README there), and the 18 geometry buffers are computed here from the official
model's definitions (OpenLane grid: rows at x_fwd = 103 - (i + 0.5) / 2, columns at
x_right = (j + 0.5) / 2 - 12, +-5 deg wedge, 1.5 m steps from z_min clamped to z_max), in float32
like the official code, independently of the package's own geometry.

It also holds what the parity tests share: the converter tool as a module, a config's model
without the ImageNet download, our forward with its outputs in the official names and layouts
(see ``tests/test_tools/test_official_parity.py`` for the correspondence), and
:class:`OfficialModels`, the session's one rebuild, checkpoint, conversion and forward per
architecture (the ``official_models`` fixture of ``tests/conftest.py``).
"""
import importlib.util
import json
import math
import os
import zlib
from pathlib import Path
from typing import Dict, Optional, Tuple

import torch
from torch import Tensor

from projects.HSDF_Lane.hsdf_lane.models.utils.official_conversion import convert

REPO_ROOT = Path(__file__).resolve().parents[1]
FIXTURE_DIR = REPO_ROOT / 'tests' / 'data' / 'official_model'
SEED = 20261217
#: Waymo camera -> OpenCV camera, left-multiplied onto road2cam by the official model.
CAMERAW2CAMERA = torch.tensor([[0., -1., 0., 0.], [0., 0., -1., 0.], [1., 0., 0., 0.],
                               [0., 0., 0., 1.]])


def _generator(name: bytes) -> torch.Generator:
    return torch.Generator().manual_seed((zlib.crc32(name) ^ SEED) & 0x7FFFFFFF)


def recipe_value(key: str, shape) -> Tensor:
    """The recipe tensor of one official key (float32)."""
    leaf = key.rsplit('.', 1)[-1]
    u = torch.rand(shape, generator=_generator(key.encode()), dtype=torch.float64) * 2 - 1
    if leaf == 'running_var':
        value = 1 + 0.25 * (u + 1)
    elif leaf == 'running_mean':
        value = 0.1 * u
    elif len(shape) >= 2:
        value = u / math.sqrt(math.prod(shape[1:]))
    elif leaf == 'weight':
        value = 1 + 0.1 * u
    else:
        value = 0.1 * u
    if key.startswith('implicit_mlp.layer2.4.'):
        value = value * 30
    return value.float()


def load_fixture(arch: str) -> dict:
    """``outputs``, ``inputs``, ``key_sums``, ``stage_probes`` of one architecture."""
    return torch.load(FIXTURE_DIR / f'{arch}_outputs.pt', weights_only=True)


def rebuild_official_state_dict(arch: str) -> Dict[str, Tensor]:
    """The official model state dict (plain keys, listing order) with the geometry buffers."""
    listing = json.loads((FIXTURE_DIR / f'{arch}_state_dict_keys.json').read_text())
    geometry = official_geometry_reference()
    state = {}
    for entry in listing['keys']:
        key, shape = entry['key'], tuple(entry['shape'])
        if entry['kind'] == 'geometry_buffer':
            state[key] = geometry[key]
        elif key.endswith('num_batches_tracked'):
            state[key] = torch.zeros(shape, dtype=torch.long)
        else:
            state[key] = recipe_value(key, shape)
        assert tuple(state[key].shape) == shape, key
    assert len(state) == listing['n_keys']
    return state


def official_geometry_reference() -> Dict[str, Tensor]:
    """The 18 geometry buffers of the official model on the OpenLane grid (float32)."""
    num_rows, num_cols, spacing, base_tau = 200, 48, 1.5, 0.3
    rows, cols = torch.meshgrid(torch.arange(num_rows, dtype=torch.float32),
                                torch.arange(num_cols, dtype=torch.float32), indexing='ij')
    forward = 103 - (rows + 0.5) / 2
    right = (cols + 0.5) / 2 - 12
    tan = torch.tan(torch.tensor(5 * math.pi / 180, dtype=torch.float32))
    z_min, z_max = -forward * tan, forward * tan
    base = torch.stack((right, forward, torch.ones_like(rows)), -1)
    num_max = int(math.ceil(float((z_max - z_min).max()) / spacing)) + 1
    steps = torch.arange(num_max, dtype=torch.float32).view(-1, 1, 1)
    unclamped = z_min[None] + steps * spacing
    z_all = torch.minimum(unclamped, z_max[None])
    pad = unclamped > z_max[None] + 1e-4
    pad[:2] = False
    valid_indices = (~pad).permute(1, 2, 0).reshape(-1).nonzero().squeeze(1)
    x_norm, y_norm = (forward - 53) / 50, right / 12
    z_norm = 2 * (z_all - z_min[None]) / (z_max - z_min).clamp(min=1e-6)[None] - 1
    coord_all = torch.stack((x_norm[..., None].expand(-1, -1, num_max),
                             y_norm[..., None].expand(-1, -1, num_max),
                             z_norm.permute(1, 2, 0)), -1)
    ref_y, ref_x = torch.meshgrid(torch.linspace(0.5, num_rows - 0.5, num_rows),
                                  torch.linspace(0.5, num_cols - 0.5, num_cols), indexing='ij')
    return {
        'matrix_cameraw2camera': CAMERAW2CAMERA.clone(),
        'xv_': rows, 'yv_': cols, 'z_min_anchor': z_min, 'z_max_anchor': z_max,
        'base_coords': base, 'x_norm': x_norm, 'y_norm': y_norm, 'z_all': z_all,
        'k_pad_mask': pad[None], '_sdf_valid_mask': (~pad).float()[None],
        'valid_indices': valid_indices,
        'adaptive_tau': (base_tau * ((z_max - z_min) / spacing).clamp(0.3, 3.0))[None, None],
        'base_coords_tiled': base[None].expand(num_max, -1, -1, -1).reshape(-1, num_cols, 3),
        'coord_norm_all': coord_all,
        'coord_valid': coord_all.reshape(-1, 3)[valid_indices],
        '_ref_2d': torch.stack((ref_x.reshape(-1) / num_cols, ref_y.reshape(-1) / num_rows),
                               -1)[None, :, None],
        'implicit_mlp.pos_encoder.freq_bands': 2.0**torch.linspace(0, 5, 6),
    }


def official_training_checkpoint(state: Dict[str, Tensor]) -> dict:
    """Wrap an official model state dict like the official training script saves it."""
    model_state = {f'model.{key}': value for key, value in state.items()}
    model_state['bce.pos_weight'] = torch.tensor([10.0])
    first = next(iter(state.values()))
    optimizer_state = dict(
        state={0: dict(step=torch.tensor(120.), exp_avg=torch.zeros_like(first),
                       exp_avg_sq=torch.zeros_like(first))},
        param_groups=[dict(lr=5e-4, betas=(0.9, 0.999), eps=1e-8, weight_decay=1e-2,
                           amsgrad=False, params=[0])])
    scheduler = dict(T_max=24, eta_min=0.0, base_lrs=[5e-4], last_epoch=3, _step_count=4,
                     _last_lr=[4.9e-4])
    return dict(model_state=model_state, optimizer_state=optimizer_state, epoch=3,
                scheduler=scheduler, wandb_run_id='abc123')


def fixture_image() -> Tensor:
    """The fixture's (1, 3, 600, 800) network input."""
    u = torch.rand((1, 3, 600, 800), generator=_generator(b'__input_image__'),
                   dtype=torch.float64)
    return ((u * 2 - 1) * 2).float()


def fixture_cameras(inputs: dict) -> Tuple[Tensor, Tensor]:
    """(K, ground2cam) of the fixture: our ground frame is the official road frame, so
    ground2cam = (Waymo camera -> OpenCV camera) @ road2cam."""
    return inputs['intrinsic'][0].float(), (CAMERAW2CAMERA.double()
                                            @ inputs['road2cam'][0].double()).float()


def load_converter():
    """The converter tool as a module (its ``main``; the conversion itself is
    :func:`~projects.HSDF_Lane.hsdf_lane.models.utils.official_conversion.convert`)."""
    path = REPO_ROOT / 'tools' / 'model_converters' / 'convert_official_hsdf_lane.py'
    spec = importlib.util.spec_from_file_location('convert_official_hsdf_lane', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def build_config_model(config: str):
    """The model of a config (path relative to the repository), no pretrained backbone."""
    from mmengine.config import Config
    from mmengine.registry import init_default_scope

    import projects.HSDF_Lane.hsdf_lane  # noqa: F401
    from projects.HSDF_Lane.hsdf_lane.registry import MODELS
    cfg = Config.fromfile(str(REPO_ROOT / config))
    cfg.model.backbone.init_cfg = None
    init_default_scope('mmdet3d')
    return MODELS.build(cfg.model)


def run_ours(model, image: Tensor, intrinsic: Tensor, ground2cam: Tensor):
    """Our outputs (official names and layouts) and stage probes for one camera.

    Args:
        model: an :class:`HSDFLane` in eval mode.
        image (Tensor): (1, 3, 600, 800) network input.
        intrinsic (Tensor): (3, 3) K of the network input.
        ground2cam (Tensor): (4, 4) ground -> OpenCV camera.

    Returns:
        tuple[dict, dict]: outputs under the official names (plus ``sample_mask``) and the
        stage probes under the fixture's names.
    """
    from projects.HSDF_Lane.hsdf_lane.structures.lane_data_sample import LaneDataSample
    sample = LaneDataSample(metainfo=dict(intrinsic=intrinsic.numpy(),
                                          ground2cam=ground2cam.numpy()))
    captured = {}
    level_module = model.neck if model.neck is not None else model.backbone
    hooks = [level_module.register_forward_hook(
        lambda _m, _i, out: captured.__setitem__('feature', out[model.hsdf_feature_level]))]
    hooks.append(model.view_transform.renderer.feature_smooth.register_forward_hook(
        lambda _m, _i, out: captured.__setitem__('bev_smooth_residual', out.clone())))
    for index, layer in enumerate(model.transformer.layers):
        hooks.append(layer.register_forward_hook(
            lambda _m, _i, out, index=index: captured.__setitem__(f'layer{index}', out)))
    with torch.no_grad():
        out = model._forward(image, [sample], with_aux=True)
        geometry = out['view_transform']
        feat = captured['feature']
        ref = model.transformer.reference_points(out['height'], intrinsic[None], ground2cam[None],
                                                 model.input_size, tuple(feat.shape[-2:]))
        p_geo = model.lspe(torch.zeros_like(out['heatmap']), out['height'])
    for hook in hooks:
        hook.remove()
    mask = geometry['sample_mask']
    hsdf_hwk = geometry['hsdf'].permute(0, 2, 3, 1)[:, mask.permute(1, 2, 0)]
    num_rows, num_cols = model.transformer.grid.shape
    ours = dict(seg=out['seg'], emb=out['embedding'], offset=out['offset'],
                heightmap=out['height'][:, 0], seg2d=out['seg_2d'], emb2d=out['embedding_2d'],
                lane_heatmap=out['heatmap'], sdf_all=geometry['hsdf'], z_all=geometry['z'][None],
                sample_mask=mask)
    probes = {
        'backbone': feat, 'fpn_first_output': feat,
        'hsdf_mlp_valid_slots': hsdf_hwk[..., None],
        'bev_smooth_residual': captured['bev_smooth_residual'],
        'heatmap_head_output': out['heatmap'],
        'geo_pos_encoding': p_geo.transpose(1, 2).reshape(1, -1, num_rows, num_cols),
        'reference_points': ref,
    }
    probes.update({f'encoder_layer_{i}_output': captured[f'layer{i}']
                   for i in range(len(model.transformer.layers))})
    return ours, probes


#: The released file name of each architecture's checkpoint (the converter picks its config).
RELEASED_NAMES = {'base': 'hsdflane.pth', 'fpn': 'hsdflane_fpn.pth'}


class OfficialModels:
    """Rebuilt official checkpoints, their conversions and our forward on them, each made once.

    Every value is made on first use and kept, so the test files that check the official
    models (parity, Apollo parity, converter, exact inference path) share one rebuild of the
    r50 state dict, one conversion and one forward per architecture. Users must not modify
    what they get (copy a state dict before changing it).

    Args:
        root (Path): an empty folder for the checkpoint files.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        self._states: Dict[str, Dict[str, Tensor]] = {}
        self._converted: Dict[str, Tuple[Path, dict]] = {}
        self._runs: Dict[str, dict] = {}

    def state_dict(self, arch: str) -> Dict[str, Tensor]:
        """The official state dict of ``arch`` (see :func:`rebuild_official_state_dict`)."""
        if arch not in self._states:
            self._states[arch] = rebuild_official_state_dict(arch)
        return self._states[arch]

    def checkpoint(self, arch: str, name: Optional[str] = None) -> Path:
        """The official training checkpoint of ``arch``, saved once under its released name;
        another ``name`` is a hard link to the same bytes in a folder of its own."""
        path = self.root / RELEASED_NAMES[arch]
        if not path.exists():
            torch.save(official_training_checkpoint(self.state_dict(arch)), path)
        if name is None or name == path.name:
            return path
        folder = self.root / f'{arch}_as_{Path(name).stem}'
        folder.mkdir(exist_ok=True)
        link = folder / name
        if not link.exists():
            os.link(path, link)
        return link

    def converted(self, arch: str) -> Tuple[Path, dict]:
        """(converted file, the converter's result) of :meth:`checkpoint` (in process)."""
        if arch not in self._converted:
            dst = self.root / f'{arch}_converted.pth'
            self._converted[arch] = dst, convert(str(self.checkpoint(arch)),
                                                                   str(dst))
        return self._converted[arch]

    def run(self, arch: str) -> dict:
        """The ``*_official`` config's model with the converted weights (strict, eval mode) and
        :func:`run_ours` on the fixture's image and camera: ``model``, ``ours``, ``probes``."""
        if arch not in self._runs:
            from mmengine.runner import load_checkpoint

            from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import \
                OFFICIAL_CONFIGS
            model = build_config_model(OFFICIAL_CONFIGS[arch])
            load_checkpoint(model, str(self.converted(arch)[0]), map_location='cpu', strict=True)
            model.eval()
            intrinsic, ground2cam = fixture_cameras(load_fixture(arch)['inputs'])
            ours, probes = run_ours(model, fixture_image(), intrinsic, ground2cam)
            self._runs[arch] = dict(model=model, ours=ours, probes=probes)
        return self._runs[arch]
