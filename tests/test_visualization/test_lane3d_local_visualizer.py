# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Lane3DLocalVisualizer: what the panels show, checked against independent computations."""
import glob
import math
import os.path as osp
import warnings

import cv2
import numpy as np
import pytest
import torch
from mmengine.structures import InstanceData, PixelData

from projects.HSDF_Lane.hsdf_lane.registry import VISUALIZERS
from projects.HSDF_Lane.hsdf_lane.structures import LaneDataSample
from projects.HSDF_Lane.hsdf_lane.visualization import Lane3DLocalVisualizer, lane_color

GRID = dict(forward_range=(3.0, 23.0), lateral_range=(-4.0, 4.0), resolution=0.5)  # 40 x 16
NET_SIZE = (96, 128)
HEIGHT, PITCH, FOCAL = 1.8, math.radians(2.0), 110.0


def _camera():
    """K of the 96 x 128 network input and ground2cam of a camera 1.8 m up, pitched 2 deg down."""
    intrinsic = np.array([[FOCAL, 0.0, 64.0], [0.0, FOCAL, 48.0], [0.0, 0.0, 1.0]])
    cos, sin = math.cos(PITCH), math.sin(PITCH)
    # ground (x right, y forward, z up) -> OpenCV (x right, y down, z forward), then pitch
    level = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, cos, -sin], [0.0, sin, cos]])
    ground2cam = np.eye(4)
    ground2cam[:3, :3] = tilt @ level
    ground2cam[:3, 3] = tilt @ np.array([0.0, HEIGHT, 0.0])
    return intrinsic, ground2cam


def _hand_projection(x, y, z, scale):
    """Pinhole projection written out for this camera (not via the package's helpers)."""
    cos, sin = math.cos(PITCH), math.sin(PITCH)
    cam_x, cam_y0, cam_z0 = x, HEIGHT - z, y  # level camera: right, down, forward
    cam_y = cos * cam_y0 - sin * cam_z0
    cam_z = sin * cam_y0 + cos * cam_z0
    return scale * (FOCAL * cam_x / cam_z + 64.0), scale * (FOCAL * cam_y / cam_z + 48.0)


def _sample(pred_lanes=(), gt_lanes=(), labels=None, pred_height=None, gt_height=None,
            gt_mask=None):
    intrinsic, ground2cam = _camera()
    sample = LaneDataSample(metainfo=dict(intrinsic=intrinsic, ground2cam=ground2cam,
                                          img_shape=NET_SIZE, file_path='validation/seg/1.jpg'))
    labels = [1] * len(pred_lanes) if labels is None else labels
    sample.pred_lanes_3d = InstanceData(points=[np.asarray(p, np.float32) for p in pred_lanes],
                                        labels=torch.tensor(labels, dtype=torch.long),
                                        scores=torch.ones(len(pred_lanes)))
    sample.gt_lanes_3d = InstanceData(points=[np.asarray(p, np.float32) for p in gt_lanes],
                                      labels=torch.ones(len(gt_lanes), dtype=torch.long))
    if pred_height is not None:
        sample.pred_height_map = PixelData(height=torch.as_tensor(pred_height)[None].float())
    if gt_height is not None:
        sample.gt_height_map = PixelData(height=torch.as_tensor(gt_height)[None].float(),
                                         mask=torch.as_tensor(gt_mask)[None].float())
    return sample


def _lane(x, z, y0=5.0, y1=22.0, n=30):
    ys = np.linspace(y0, y1, n)
    return np.stack([np.full(n, x), ys, np.full(n, z)], axis=1)


@pytest.fixture(scope='module')
def visualizer():
    return Lane3DLocalVisualizer.get_instance('test_lane3d_visualizer', bev_grid=GRID,
                                              color_by='category')


def test_registered():
    assert VISUALIZERS.get('Lane3DLocalVisualizer') is Lane3DLocalVisualizer


@pytest.mark.parametrize('scale', [1, 2])
def test_lane_lands_on_projected_pixels(visualizer, scale):
    """A lane at x = 1.5 m, z = 0.3 m is drawn where the hand projection puts it, on the
    network-input image and on an image twice its size (K rescaled)."""
    image = np.zeros((NET_SIZE[0] * scale, NET_SIZE[1] * scale, 3), np.uint8)
    lane = _lane(1.5, 0.3)
    drawn = visualizer.draw_image_panel(image, _sample([lane], labels=[7]), draw_gt=False)
    color = np.array(lane_color(0, 7, 'category'))
    hits = 0
    for x, y, z in lane[::3]:
        u, v = _hand_projection(x, y, z, scale)
        pixel = drawn[int(round(v)), int(round(u))]
        assert np.abs(pixel.astype(int) - color).max() <= 40, (u, v, pixel, color)
        hits += 1
        # 8 px to the side there is nothing (the lane is 3 px wide)
        side = drawn[int(round(v)), min(int(round(u)) + 8, image.shape[1] - 1)]
        assert side.max() == 0
    assert hits >= 8
    assert image.max() == 0  # the input is not modified


def test_gt_is_red_and_dashed(visualizer):
    image = np.zeros((NET_SIZE[0] * 2, NET_SIZE[1] * 2, 3), np.uint8)
    lane = _lane(-1.0, 0.0, y0=4.0, y1=8.0, n=200)
    drawn = visualizer.draw_image_panel(image, _sample(gt_lanes=[lane]), draw_pred=False)
    red = (drawn[..., 0] > 150) & (drawn[..., 1] < 60) & (drawn[..., 2] < 60)
    on = []
    for x, y, z in lane[::5]:
        u, v = _hand_projection(x, y, z, 2)
        patch = red[int(round(v)) - 1:int(round(v)) + 2, int(round(u)) - 1:int(round(u)) + 2]
        on.append(bool(patch.any()))
    assert red.sum() > 0
    assert 0.25 < np.mean(on) < 0.9  # dashed: red along part of the lane, gaps elsewhere


def test_lane_behind_camera_is_cut(visualizer):
    image = np.zeros((*NET_SIZE, 3), np.uint8)
    lane = np.stack([np.full(20, 0.5), np.linspace(-10.0, 10.0, 20), np.zeros(20)], axis=1)
    drawn = visualizer.draw_image_panel(image, _sample([lane]), draw_gt=False)
    assert drawn.any()
    u, v = _hand_projection(0.5, 10.0, 0.0, 1)
    assert drawn[int(round(v)), int(round(u))].any()


def test_height_colour_bars_span_the_maps(visualizer):
    rows, cols = 40, 16
    rng = np.random.default_rng(0)
    pred = rng.uniform(-0.3, 1.7, (rows, cols))
    pred[0, 0], pred[1, 1] = -0.3, 1.7
    gt = rng.uniform(0.0, 1.2, (rows, cols))
    mask = np.ones((rows, cols))
    mask[:5] = 0.0
    gt[:5] = 50.0  # invalid cells: must not widen the height bar nor the error bar
    gt[10, 3] = -0.9  # the lowest valid value of both maps
    image = np.zeros((*NET_SIZE, 3), np.uint8)
    fig, info = visualizer.build_figure(image, _sample(pred_height=pred, gt_height=gt,
                                                       gt_mask=mask))
    visualizer.render(fig)
    height_bar, error_bar = info['colorbars']['height'], info['colorbars']['error']
    assert height_bar.ax.get_ylim() == pytest.approx((-0.9, 1.7), abs=1e-5)
    valid = mask > 0
    bound = np.abs(pred - gt)[valid].max()
    assert error_bar.ax.get_ylim() == pytest.approx((-bound, bound), abs=1e-5)
    # the GT panel shows the valid cells only and the error panel pred - GT
    gt_panel, error_panel = info['axes']['height'][1].images[0], info['axes']['height'][2]
    shown = np.ma.filled(gt_panel.get_array().astype(float), np.nan)
    assert np.isnan(shown[:5]).all() and np.allclose(shown[5:], gt[5:])
    shown_error = np.ma.filled(error_panel.images[0].get_array().astype(float), np.nan)
    assert np.allclose(shown_error[valid], (pred - gt)[valid])
    assert info['colorbars']['height'].ax.get_ylabel() == 'height (m)'


def test_bev_and_3d_panels_plot_the_lanes(visualizer):
    pred, gt = _lane(1.5, 0.3), _lane(-2.0, 0.1)
    fig, info = visualizer.build_figure(np.zeros((*NET_SIZE, 3), np.uint8),
                                        _sample([pred], [gt]))
    bev = info['axes']['bev']
    solid = [line for line in bev.lines if line.get_linestyle() == '-']
    dashed = [line for line in bev.lines if line.get_linestyle() == '--']
    assert len(solid) == 1 and len(dashed) == 1
    assert np.allclose(solid[0].get_xdata(), pred[:, 0])
    assert np.allclose(dashed[0].get_ydata(), gt[:, 1])
    assert bev.get_xlim() == (-4.0, 4.0) and bev.get_ylim() == (3.0, 23.0)
    lines_3d = info['axes']['lanes_3d'].lines
    z_values = sorted(float(np.mean(line.get_data_3d()[2])) for line in lines_3d)
    assert z_values == pytest.approx([0.1, 0.3], abs=1e-6)


def test_add_datasample_writes_to_the_backends(tmp_path):
    vis = Lane3DLocalVisualizer.get_instance(
        'test_lane3d_backends', bev_grid=GRID, save_dir=str(tmp_path),
        vis_backends=[dict(type='LocalVisBackend'), dict(type='TensorboardVisBackend')])
    sample = _sample([_lane(1.5, 0.3)], pred_height=np.zeros((40, 16)))
    vis.add_datasample('frame', np.zeros((*NET_SIZE, 3), np.uint8), sample, step=3)
    written = cv2.imread(str(tmp_path / 'vis_data' / 'vis_image' / 'frame_3.png'))
    assert written.shape[0] == 720 and written.shape[2] == 3  # 9 inches at 80 dpi
    assert (written < 128).any()  # not a blank canvas
    vis.close()
    assert glob.glob(osp.join(str(tmp_path), '**', 'events.out.tfevents.*'), recursive=True)
    out_file = tmp_path / 'out.png'
    vis.add_datasample('frame', np.zeros((*NET_SIZE, 3), np.uint8), sample, out_file=str(out_file))
    assert cv2.imread(str(out_file)).shape == written.shape


def _texts(fig):
    return [text.get_text() for ax in fig.axes for text in ax.texts]


@pytest.mark.parametrize('maps,expected', [
    (dict(pred_height=True, gt_height=True), ['height map (pred)', 'height map (GT)',
                                              'error pred - GT']),
    (dict(pred_height=True), ['height map (pred)']),
    (dict(gt_height=True), ['height map (GT)']),
    ({}, []),
])
def test_only_panels_with_content_and_no_layout_warning(visualizer, maps, expected):
    """Height panels exist only for the maps given (error only with both), no panel is an
    empty label, and the constrained layout is applied (any warning is an error here)."""
    rows, cols = 40, 16
    rng = np.random.default_rng(1)
    pred = rng.uniform(-0.5, 0.5, (rows, cols)) if maps.get('pred_height') else None
    gt = rng.uniform(-0.5, 0.5, (rows, cols)) if maps.get('gt_height') else None
    sample = _sample([_lane(1.5, 0.3)], [_lane(-2.0, 0.1)] if gt is not None else (),
                     pred_height=pred, gt_height=gt, gt_mask=np.ones((rows, cols)))
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        fig, info = visualizer.build_figure(np.zeros((*NET_SIZE, 3), np.uint8), sample)
        drawn = visualizer.render(fig)
    assert [ax.get_title() for ax in info['axes']['height']] == expected
    assert set(info['colorbars']) == ({'height'} if expected else set()) | (
        {'error'} if len(expected) == 3 else set())
    assert _texts(fig) == []
    # every panel got room: no axes collapsed, each at least an inch wide in the figure
    for ax in [info['axes']['image'], info['axes']['lanes_3d'], info['axes']['bev'],
               *info['axes']['height']]:
        box = ax.get_position()
        assert box.width * fig.get_figwidth() > 1.0 and box.height * fig.get_figheight() > 1.0
    assert drawn.shape[0] == 720
    # the figure is as wide as its columns: fewer maps, narrower figure
    assert fig.get_figwidth() == pytest.approx(visualizer._layout(NET_SIZE, len(expected))[0]
                                               .get_figwidth())


def test_3d_view_scales_the_axes_in_metres(visualizer):
    """x and y of the 3D view are equally scaled; z equally too or stretched by the factor
    its label names."""
    flat = _sample([_lane(1.5, 0.3)])
    fig, info = visualizer.build_figure(np.zeros((*NET_SIZE, 3), np.uint8), flat)
    ax = info['axes']['lanes_3d']
    box = ax.get_box_aspect()
    spans = [np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()), np.ptp(ax.get_zlim3d())]
    assert box[0] / spans[0] == pytest.approx(box[1] / spans[1])
    stretch = (box[2] / spans[2]) / (box[0] / spans[0])
    label = ax.get_zlabel()
    assert stretch == pytest.approx(round(stretch))
    assert label == ('z (m)' if round(stretch) == 1 else f'z (m, x{round(stretch)})')
    # a lane 10 m high needs no stretching in a window 8 m wide
    steep = _lane(1.5, 0.0)
    steep[:, 2] = np.linspace(0.0, 10.0, len(steep))
    fig, info = visualizer.build_figure(np.zeros((*NET_SIZE, 3), np.uint8), _sample([steep]))
    assert info['axes']['lanes_3d'].get_zlabel() == 'z (m)'


def test_bad_input(visualizer):
    sample = _sample([_lane(1.5, 0.3)])
    with pytest.raises(ValueError, match='uint8'):
        visualizer.build_figure(np.zeros((*NET_SIZE, 3), np.float32), sample)
    with pytest.raises(ValueError, match='BEV grid'):
        visualizer.build_figure(np.zeros((*NET_SIZE, 3), np.uint8),
                                _sample(pred_height=np.zeros((10, 10))))
    with pytest.raises(ValueError, match='color_by'):
        Lane3DLocalVisualizer.get_instance('test_lane3d_bad_colors', color_by='rainbow')
    no_grid = Lane3DLocalVisualizer.get_instance('test_lane3d_no_grid')
    with pytest.raises(RuntimeError, match='set_bev_grid'):
        no_grid.build_figure(np.zeros((*NET_SIZE, 3), np.uint8), sample)
