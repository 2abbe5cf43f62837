# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/deployment/pytorch2onnx.py: the CPU demo model (random weights) exported at opset 17
(the training graph by default, the exact inference path on request) runs in onnxruntime with
every output within 1e-4 of its largest magnitude, and the NumPy post-processing of the ONNX outputs gives the lanes of
``HSDFLane.predict``."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from mmengine.runner import save_checkpoint

from projects.HSDF_Lane.hsdf_lane.apis import onnx_export
from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.structures import LaneDataSample

onnxruntime = pytest.importorskip(
    'onnxruntime', reason='onnxruntime is not installed (pip install -r requirements/deploy.txt)')
onnx = pytest.importorskip('onnx', reason='onnx is not installed (requirements/deploy.txt)')

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG = REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'


@pytest.fixture(scope='module')
def exported(tmp_path_factory):
    """A random-weight demo checkpoint and its ONNX export through the command line."""
    root = tmp_path_factory.mktemp('onnx')
    cfg = Config.fromfile(str(CONFIG))
    init_default_scope('mmdet3d')
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    # non-trivial BatchNorm statistics, so that eval mode is exercised
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 1.5)
    checkpoint = root / 'random.pth'
    save_checkpoint(model.state_dict(), str(checkpoint))
    out = root / 'model.onnx'
    proc = subprocess.run(
        [sys.executable, 'tools/deployment/pytorch2onnx.py', str(CONFIG), str(checkpoint),
         '--out', str(out), '--opset', '17', '--verify', '--repeats', '2', '--threads', '1'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=900,
        env=dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1'))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return cfg, checkpoint, out, proc.stdout


def test_cli_reports_parity_and_latency(exported):
    _, _, out, stdout = exported
    assert out.is_file()
    assert 'parity passed' in stdout and 'identical' in stdout, stdout
    errors = [float(line.split('=')[-1]) for line in stdout.splitlines() if '/ max |torch|' in line]
    assert len(errors) == 4 and max(errors) <= 1e-4, stdout
    assert 'onnxruntime' in stdout and 'PyTorch' in stdout


def test_graph_has_grid_sample_at_opset_17(exported):
    """The default export traces the training graph, whose samplers are GridSample nodes."""
    _, _, out, stdout = exported
    assert 'training_graph path' in stdout
    graph = onnx.load(str(out))
    assert max(op.version for op in graph.opset_import if op.domain in ('', 'ai.onnx')) == 17
    ops = {node.op_type for node in graph.graph.node}
    assert 'GridSample' in ops, sorted(ops)
    assert [i.name for i in graph.graph.input] == ['images', 'intrinsic', 'ground2cam']
    assert [o.name for o in graph.graph.output] == ['seg', 'embedding', 'offset', 'height']


def test_onnx_lanes_match_predict_on_another_camera(exported):
    """A camera and image other than the export's: same maps (<= 1e-4) and same lanes."""
    cfg, checkpoint, out, _ = exported
    tool = onnx_export  # the module behind the pytorch2onnx.py command line
    model, _ = tool.build_model(str(CONFIG), str(checkpoint))
    images, intrinsic, ground2cam = tool.example_inputs(model, batch_size=1, seed=7)
    ground2cam[:, 1, 3] += 0.3  # camera 0.3 m higher: a different projection
    intrinsic[:, 0, 0] *= 0.9
    sample = LaneDataSample(metainfo=dict(intrinsic=intrinsic[0].numpy(),
                                          ground2cam=ground2cam[0].numpy()))
    with torch.no_grad():
        outputs = model._forward(images, [sample])
    # random weights: a threshold at the 80th percentile of the logits gives lanes to compare
    threshold = float(np.quantile(outputs['seg'].numpy(), 0.8))
    post_processor = dict(cfg.model.post_processor, bev_grid=model.bev_grid,
                          seg_threshold=threshold, min_cluster_size=3)
    detector = tool.OnnxLaneDetector(str(out), post_processor, threads=1)
    model.post_processor = detector.post_processor
    with torch.no_grad():
        predicted = model.predict(images, [sample])[0]
    assert len(predicted.pred_lanes_3d.points) > 0
    maps = detector.run_network(images.numpy(), intrinsic.numpy(), ground2cam.numpy())
    for name in tool.OUTPUT_NAMES:
        reference = outputs[name].numpy()
        assert np.abs(maps[name] - reference).max() <= 1e-4 * np.abs(reference).max(), name
    lanes = detector(images.numpy(), intrinsic.numpy(), ground2cam.numpy())[0]
    assert tool.same_lanes(lanes, predicted.pred_lanes_3d)


def test_bad_opset_is_refused():
    tool = onnx_export  # the module behind the pytorch2onnx.py command line
    with pytest.raises(ValueError, match='opset'):
        tool.export_onnx(None, 'unused.onnx', opset=15)


def test_both_inference_paths_export_with_parity(tmp_path):
    """The training graph (the CLI's default) and the exact path both export; onnxruntime
    reproduces each (<= 1e-4 of each output's max) on a camera other than the export's."""
    tool = onnx_export  # the module behind the pytorch2onnx.py command line
    torch.manual_seed(0)
    cfg = Config.fromfile(str(CONFIG))
    init_default_scope('mmdet3d')
    model = MODELS.build(cfg.model).eval()
    images, intrinsic, ground2cam = tool.example_inputs(model, batch_size=1, seed=3)
    ground2cam[:, 1, 3] -= 0.4
    for path in tool.EXPORT_PATHS:
        out = tmp_path / f'{path}.onnx'
        tool.export_onnx(model, str(out), inference_path=path)
        ops = {node.op_type for node in onnx.load(str(out)).graph.node}
        assert ('GridSample' in ops) == (path == 'training_graph'), (path, sorted(ops))
        detector = tool.OnnxLaneDetector(str(out), dict(cfg.model.post_processor,
                                                        bev_grid=model.bev_grid), threads=1)
        maps = detector.run_network(images.numpy(), intrinsic.numpy(), ground2cam.numpy())
        with torch.no_grad():
            reference = tool.LaneOnnxWrapper(model, path)(images, intrinsic, ground2cam)
        for name, expected in zip(tool.OUTPUT_NAMES, reference):
            expected = expected.numpy()
            assert np.abs(maps[name] - expected).max() <= 1e-4 * np.abs(expected).max(), (path,
                                                                                          name)
    assert model.test_cfg is None or 'camera_cache' not in (model.test_cfg or {})
    with pytest.raises(ValueError, match='inference_path'):
        tool.LaneOnnxWrapper(model, 'fast')
