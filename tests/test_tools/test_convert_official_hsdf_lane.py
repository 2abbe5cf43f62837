# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/model_converters/convert_official_hsdf_lane.py: mapping, refusals and loading.

Uses the FPN architecture (the cheaper model); ``test_official_parity.py`` converts both and
checks the converted weights numerically. The conversion runs the tool as a subprocess; the
runs it must refuse call its ``main`` in process (same exit status and message).
"""
import contextlib
import copy
import io
import os
import subprocess
import sys

import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from mmengine.runner import Runner, load_checkpoint
from official_model_fixture import (REPO_ROOT, load_converter, official_geometry_reference,
                                    official_training_checkpoint)

from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
    OFFICIAL_CONFIGS, RELEASED_FILES, OfficialCheckpointError, convert_official_state_dict,
    detect_official_arch, map_official_key, remap_older_layout, split_official_checkpoint)
from projects.HSDF_Lane.hsdf_lane.models.utils.official_geometry import (
    compare_geometry_buffers, official_geometry_buffers)
from projects.HSDF_Lane.hsdf_lane.models.utils.official_conversion import default_config
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

# one pytest-xdist worker runs every test of the session's official models (built once there)
pytestmark = pytest.mark.xdist_group('official_models')

TOOL = 'tools/model_converters/convert_official_hsdf_lane.py'
PAPER_FPN_CONFIG = 'configs/hsdf_lane/hsdf-lane_r50-fpn_8xb4-24e_openlane-1000.py'


def _build(config: str):
    import projects.HSDF_Lane.hsdf_lane  # noqa: F401
    cfg = Config.fromfile(str(REPO_ROOT / config))
    init_default_scope('mmdet3d')
    return cfg, MODELS.build(cfg.model)


def _run_tool(*args):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1')
    return subprocess.run([sys.executable, TOOL, *map(str, args)], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


def _run_refused(*args) -> subprocess.CompletedProcess:
    """The tool's ``main`` in this process, for the runs it must refuse: exit status and stderr
    as a subprocess would give them (``sys.exit(message)``: status 1, message on stderr). The
    ``converted`` fixture runs the tool as a real subprocess."""
    stderr = io.StringIO()
    code = 0
    with contextlib.chdir(REPO_ROOT), contextlib.redirect_stderr(stderr):
        try:
            load_converter().main([str(arg) for arg in args])
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 1
            if not isinstance(exit_.code, (int, type(None))):
                print(exit_.code, file=sys.stderr)
    return subprocess.CompletedProcess(args, code, '', stderr.getvalue())


@pytest.fixture(scope='module')
def official_fpn(official_models):
    """The session's official fpn state dict (tests copy it before changing it)."""
    return official_models.state_dict('fpn')


@pytest.fixture(scope='module')
def fpn_model():
    return _build(OFFICIAL_CONFIGS['fpn'])[1]


@pytest.fixture(scope='module')
def converted(official_models, tmp_path_factory):
    """The CLI run on an official training checkpoint: (output path, stdout + stderr)."""
    tmp = tmp_path_factory.mktemp('convert')
    src, dst = tmp / 'hsdflane_fpn.pth', tmp / 'converted.pth'
    os.link(official_models.checkpoint('fpn'), src)  # the session's file, same bytes
    proc = _run_tool(src, dst)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return dst, proc.stdout + proc.stderr


def test_key_map_examples():
    cases = {
        ('base', 'bb.6.5.conv3.weight'): 'backbone.layer3.5.conv3.weight',
        ('base', 'bb.1.running_var'): 'backbone.bn1.running_var',
        ('fpn', 'stem.0.weight'): 'backbone.conv1.weight',
        ('fpn', 'fpn.layer_blocks.2.bias'): 'neck.fpn_convs.2.conv.bias',
        ('fpn', 'pe.0.col_embed.weight'): 'lspe.row_embedding.weight',
        ('fpn', 'pe.0.row_embed.weight'): 'lspe.column_embedding.weight',
        ('fpn', 'el.3.ffn.linear2.bias'): 'transformer.layers.3.ffn.layers.1.bias',
        ('fpn', 'el.1.cross_attn.sampling_offsets.weight'):
        'transformer.layers.1.cross_attn.sampling_offsets.weight',
        ('base', 'lane_head.bev_up_new.1.module.5.running_mean'):
        'lane_head.lift_block.body.2.bn.running_mean',
        ('base', 'lane_head.bev_up_new.3.downsample.weight'):
        'lane_head.reduce_block.shortcut.weight',
        ('base', 'lane_head.head.m_offset_new.6.bias'):
        'lane_head.branches.branches.offset.2.bias',
        ('base', 'lane_head_2d.head.neck.4.weight'): 'aux_head_2d.branches.neck.1.bn.weight',
        ('base', 'heatmap_head.3.weight'): 'heatmap_head.heatmap_conv.weight',
        ('base', 'bev_smooth.2.num_batches_tracked'):
        'view_transform.renderer.feature_smooth.2.num_batches_tracked',
    }
    for (arch, key), expected in cases.items():
        assert map_official_key(key, arch) == expected, key
    assert map_official_key('something.else', 'base') is None


def test_converted_checkpoint_loads_strictly(converted, fpn_model, official_fpn):
    dst, log = converted
    checkpoint = torch.load(dst, weights_only=True)
    meta = checkpoint['meta']
    assert meta['source'] == 'hsdflane_fpn.pth' and meta['arch'] == 'fpn'
    assert meta['converter_version'] and len(meta['source_sha256']) == 64
    assert meta['config'] == OFFICIAL_CONFIGS['fpn'] and meta['source_epoch'] == 3
    model = copy.deepcopy(fpn_model)
    load_checkpoint(model, str(dst), map_location='cpu', strict=True)
    state = model.state_dict()
    assert torch.equal(state['lspe.row_embedding.weight'], official_fpn['pe.0.col_embed.weight'])
    assert torch.equal(state['neck.lateral_convs.1.conv.weight'],
                       official_fpn['fpn.inner_blocks.1.weight'])
    for line in ('mapped 1:1 (same shape): 630 (renamed 630, same name 0)',
                 'reshaped / transposed:   0', 'dropped:                 18 geometry buffers',
                 "model_state['bce.pos_weight'] (loss buffer)",
                 "checkpoint['optimizer_state']", "checkpoint['wandb_run_id']", 'time: load'):
        assert line in log, line


def test_runner_load_from_converted(converted, tmp_path):
    """What tools/train.py --cfg-options load_from=OUT.pth and tools/test.py OUT.pth do."""
    dst, _ = converted
    cfg = Config.fromfile(str(REPO_ROOT / OFFICIAL_CONFIGS['fpn']))
    cfg.work_dir = str(tmp_path)
    cfg.load_from = str(dst)
    runner = Runner.from_cfg(cfg)
    runner.load_or_resume()
    expected = torch.load(dst, weights_only=True)['state_dict']
    state = runner.model.state_dict()
    assert state.keys() == expected.keys()
    assert all(torch.equal(state[key], expected[key]) for key in expected)


def test_paper_config_refuses_official_weights(converted):
    dst, _ = converted
    _, paper_model = _build(PAPER_FPN_CONFIG)
    with pytest.raises(RuntimeError, match='hsdf-lane_r50-fpn_8xb4-24e_openlane-1000_official'):
        load_checkpoint(paper_model, str(dst), map_location='cpu', strict=False)
    proc = _run_refused(dst.parent / 'hsdflane_fpn.pth', dst.parent / 'x.pth', '--config',
                     PAPER_FPN_CONFIG)
    assert proc.returncode != 0 and 'model.lspe.geo_encoding' in proc.stderr
    assert not (dst.parent / 'x.pth').exists()


def test_rejects_non_official_checkpoints(official_fpn, fpn_model, tmp_path):
    target = fpn_model.state_dict()
    with pytest.raises(OfficialCheckpointError, match='mmengine checkpoint'):
        split_official_checkpoint(dict(state_dict={}, meta={}))
    with pytest.raises(OfficialCheckpointError, match='cannot tell'):
        detect_official_arch(['backbone.conv1.weight', 'neck.fpn_convs.0.conv.weight'])
    broken = dict(official_fpn)
    broken['el.0.norm9.weight'] = broken.pop('el.0.norm3.weight')
    broken['pe.0.row_embed.weight'] = torch.zeros(47, 128)
    with pytest.raises(OfficialCheckpointError) as error:
        convert_official_state_dict(broken, target, 'fpn')
    message = str(error.value)
    assert 'el.0.norm9.weight' in message and 'pe.0.row_embed.weight (47, 128)' in message
    incomplete = {k: v for k, v in official_fpn.items() if not k.startswith('heatmap_head.')}
    with pytest.raises(OfficialCheckpointError, match='heatmap_head.heatmap_conv.weight'):
        convert_official_state_dict(incomplete, target, 'fpn')
    src = tmp_path / 'base_keys_as_fpn.pth'
    torch.save(dict(model_state={'model.bb.0.weight': torch.zeros(1)}), src)
    proc = _run_refused(src, tmp_path / 'out.pth', '--arch', 'fpn')
    assert proc.returncode != 0 and "official 'base' model" in proc.stderr
    assert not (tmp_path / 'out.pth').exists()


def test_geometry_buffers_compared(fpn_model):
    reference = official_geometry_reference()
    ours = official_geometry_buffers(fpn_model)
    differences = compare_geometry_buffers(reference, ours)
    assert set(differences) == set(reference) and max(differences.values()) < 1e-5
    shifted = dict(reference, z_all=reference['z_all'] + 0.05)
    with pytest.raises(ValueError, match="'z_all' differs"):
        compare_geometry_buffers(shifted, ours)
    indices = reference['valid_indices'].clone()
    indices[5] += 1
    with pytest.raises(ValueError, match="'valid_indices' differs"):
        compare_geometry_buffers(dict(reference, valid_indices=indices), ours)
    with pytest.raises(ValueError, match="'coord_valid' has shape"):
        compare_geometry_buffers(dict(reference, coord_valid=reference['coord_valid'][:-1]),
                                 ours)


# Every layout the authors' loader (tools/val_openlane.py, models/util/load_model.py) reads:
# name -> (checkpoint built from the plain official state dict, expected dropped entries).
LOSS_BUFFERS = {'bce.pos_weight': torch.tensor([10.0]), '_gauss_kernel': torch.ones(1, 1, 5, 5),
                '_gauss_kernel_13': torch.ones(13), 'loss.heatmap.kernel': torch.ones(3),
                'loss.sdf.scale': torch.tensor(1.0)}


def _layout(name, state):
    if name == 'model_state, model.':
        return dict(model_state={f'model.{k}': v for k, v in state.items()}, epoch=7), [
            "checkpoint['epoch']"]
    if name == 'model_state, module.model.':
        return dict(model_state={f'module.model.{k}': v for k, v in state.items()}), []
    if name == 'model_state, module.':
        return dict(model_state={f'module.{k}': v for k, v in state.items()}), []
    if name == 'state_dict, model.':
        return dict(state_dict={f'model.{k}': v for k, v in state.items()}), []
    if name == 'bare, no prefix':
        return dict(state), []
    if name == 'loss buffers':
        model_state = {f'model.{k}': v for k, v in state.items()}
        model_state.update({f'model.{k}' if k != 'bce.pos_weight' else k: v
                            for k, v in LOSS_BUFFERS.items()})
        expected = [f"model_state[{k if k == 'bce.pos_weight' else 'model.' + k!r}] "
                    f'(loss buffer)' for k in LOSS_BUFFERS]
        return dict(model_state=model_state), expected
    raise KeyError(name)


@pytest.mark.parametrize('layout', ['model_state, model.', 'model_state, module.model.',
                                    'model_state, module.', 'state_dict, model.',
                                    'bare, no prefix', 'loss buffers'])
def test_every_layout_of_the_authors_loader(layout, official_fpn, fpn_model):
    reference, _, _ = convert_official_state_dict(official_fpn, fpn_model.state_dict(), 'fpn')
    checkpoint, expected_dropped = _layout(layout, official_fpn)
    official, dropped = split_official_checkpoint(checkpoint, source='x.pth')
    assert sorted(dropped) == sorted(expected_dropped)
    assert list(official) == list(official_fpn)
    state, _, stats = convert_official_state_dict(official, fpn_model.state_dict(), 'fpn')
    assert stats['geometry_buffers'] == 18 and state.keys() == reference.keys()
    assert all(state[key] is not reference[key] and torch.equal(state[key], reference[key])
               for key in reference)


def test_prefixes_that_collide_are_refused(official_fpn):
    checkpoint = dict(model_state={'model.bb.0.weight': torch.zeros(1),
                                   'module.bb.0.weight': torch.zeros(1)})
    with pytest.raises(OfficialCheckpointError, match="are the same key 'bb.0.weight'"):
        split_official_checkpoint(checkpoint)


OLDER_COORD_EMBED = {  # Linear, BatchNorm, ReLU, Linear (the older implicit-field layout)
    'implicit_mlp.coord_embed.0.weight': (64, 39), 'implicit_mlp.coord_embed.0.bias': (64, ),
    'implicit_mlp.coord_embed.1.weight': (64, ), 'implicit_mlp.coord_embed.1.bias': (64, ),
    'implicit_mlp.coord_embed.1.running_mean': (64, ),
    'implicit_mlp.coord_embed.1.running_var': (64, ),
    'implicit_mlp.coord_embed.1.num_batches_tracked': (),
    'implicit_mlp.coord_embed.3.weight': (64, 64), 'implicit_mlp.coord_embed.3.bias': (64, ),
}


def _older_layout(state):
    older = dict(state)
    for key, shape in OLDER_COORD_EMBED.items():
        older[key] = torch.zeros(shape)
    return older


def test_older_coord_embed_layout_remapped_as_the_authors_loader():
    state = {'implicit_mlp.compress.0.weight': torch.zeros(2)}
    remapped, older = remap_older_layout(_older_layout(state))
    assert sorted(older) == sorted(k for k in OLDER_COORD_EMBED if '.0.' not in k)
    assert sorted(remapped) == sorted(['implicit_mlp.compress.0.weight',
                                       'implicit_mlp.coord_embed.0.weight',
                                       'implicit_mlp.coord_embed.0.bias',
                                       'implicit_mlp.coord_embed.2.weight',
                                       'implicit_mlp.coord_embed.2.bias'])
    # index 1 without running statistics is not a BatchNorm: kept
    plain = {'a.coord_embed.1.weight': torch.zeros(1)}
    assert remap_older_layout(plain) == (plain, [])


def test_older_coord_embed_layout_refused_naming_the_keys(official_fpn, fpn_model, tmp_path):
    with pytest.raises(OfficialCheckpointError) as error:
        convert_official_state_dict(_older_layout(official_fpn), fpn_model.state_dict(), 'fpn')
    message = str(error.value)
    assert 'older official layout' in message and 'has a coord_embed module' in message
    assert 'implicit_mlp.coord_embed.3.weight' in message
    assert 'implicit_mlp.coord_embed.1.running_var' in message
    src = tmp_path / 'older.pth'
    torch.save(official_training_checkpoint(_older_layout(official_fpn)), src)
    proc = _run_refused(src, tmp_path / 'out.pth')
    assert proc.returncode != 0 and 'implicit_mlp.coord_embed.3.bias' in proc.stderr
    assert not (tmp_path / 'out.pth').exists()


def test_mmengine_checkpoints_refused_before_unpickling(converted, tmp_path):
    """A training checkpoint (weights_only cannot read its message hub) and a converted one."""
    from mmengine.logging import MessageHub
    hub = MessageHub.get_instance('convert_official_test')
    hub.update_scalar('train/loss', 1.5)
    trained = tmp_path / 'epoch_12.pth'
    torch.save(dict(meta=dict(epoch=12, iter=480, mmengine_version='0.10.7'),
                    state_dict={'backbone.conv1.weight': torch.zeros(2)},
                    message_hub=hub.state_dict()), trained)
    with pytest.raises(Exception):  # what the plain loader says about such a file
        torch.load(trained, weights_only=True)
    proc = _run_refused(trained, tmp_path / 'out.pth')
    assert proc.returncode != 0 and 'trust-checkpoint' not in proc.stderr
    assert 'an mmengine checkpoint ("state_dict" + "meta", saved by mmengine' in proc.stderr
    assert f'python tools/test.py CONFIG {trained}' in proc.stderr
    dst, _ = converted
    proc = _run_refused(dst, tmp_path / 'again.pth')
    assert proc.returncode != 0 and 'already converted' in proc.stderr
    assert not (tmp_path / 'out.pth').exists() and not (tmp_path / 'again.pth').exists()


def test_released_file_names_pick_their_config():
    for name, (arch, config) in RELEASED_FILES.items():
        assert default_config(f'/downloads/{name}', arch) == str(REPO_ROOT / config)
    assert default_config('best.pth', 'base') == str(REPO_ROOT / OFFICIAL_CONFIGS['base'])
    # a released name with the other architecture's keys: the architecture decides
    assert default_config('hsdflane_apollo_standard.pth', 'fpn') == str(
        REPO_ROOT / OFFICIAL_CONFIGS['fpn'])
