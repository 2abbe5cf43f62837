# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Run HSDF-Lane on one image with its camera, draw the figure, write the OpenLane prediction.

Example::

    python demo/lane3d_demo.py IMAGE CAMERA_JSON CONFIG [CHECKPOINT] --out-dir DIR [--device cpu]

``CAMERA_JSON`` is an OpenLane annotation JSON (its ``intrinsic`` and ``extrinsic`` are used;
its ``file_path`` names the frame and its lanes are drawn as GT) or a small
``{"intrinsic": [[...]], "extrinsic": [[...]]}`` file. ``intrinsic`` is K of IMAGE as given.
With ``--camera-convention ground2cam`` the ``extrinsic`` is the ground -> OpenCV camera
transform instead of OpenLane's Waymo camera -> vehicle. ``--height-map`` adds the frame's GT
height map (an ``.npy`` file of the data set, read as the config's ``LoadLaneHeightMap`` reads
it), which adds the GT height and error panels. Writes ``DIR/<image stem>.png`` (the figure of
``Lane3DLocalVisualizer``: only the panels there is content for) and the official OpenLane
prediction JSON ``DIR/predictions/<file_path>.json`` (the writer of
``OpenLaneMetric(format_only=True)``), which ``tools/eval_openlane.py --pred-dir
DIR/predictions`` scores. See ``docs/inference_and_visualization.md``.

The figures of ``docs/figures/`` (a frame of the synthetic validation split, the checkpoint of
the main job, i.e. the CPU demo; training is not bit-reproducible across machines, so another
run draws slightly other lanes)::

    bash tools/run_main_job.sh
    C=configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py
    K=work_dirs/demo_synthetic/epoch_5.pth
    D=data/synthetic_openlane
    F=segment-5699413736014242451_8007_000_8027_000_with_camera_labels/158009080868553695
    # with GT (lanes of the annotation JSON, GT height map): lane3d_demo_synthetic_gt.png
    python demo/lane3d_demo.py $D/images/validation/$F.jpg $D/lane3d_1000/validation/$F.json \
        $C $K --height-map $D/heightmap_validation/$F.npy --out-dir work_dirs/fig_gt
    # without GT (only the camera of the JSON): lane3d_demo_synthetic_no_gt.png
    python demo/lane3d_demo.py $D/images/validation/$F.jpg $D/lane3d_1000/validation/$F.json \
        $C $K --no-gt --out-dir work_dirs/fig_no_gt
    # random weights (no CHECKPOINT; --seed 0): lane3d_demo_synthetic_random_weights.png
    python demo/lane3d_demo.py $D/images/validation/$F.jpg $D/lane3d_1000/validation/$F.json \
        $C --seed 0 --out-dir work_dirs/fig_random

mmcv, mmengine and the plugin (torch) are imported after the arguments are parsed.
"""
import argparse
import json
import os
import os.path as osp

import numpy as np


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('image', help='camera image (any size)')
    parser.add_argument('camera_json', help='OpenLane annotation JSON or {"intrinsic", '
                        '"extrinsic"} file')
    parser.add_argument('config', help='model config')
    parser.add_argument('checkpoint', nargs='?', help='checkpoint (random weights without it)')
    parser.add_argument('--out-dir', required=True, help='output directory')
    parser.add_argument('--device', default='cpu', help="'cpu' or 'cuda[:N]'")
    parser.add_argument('--camera-convention', choices=('openlane', 'ground2cam'),
                        default='openlane', help='meaning of "extrinsic" in CAMERA_JSON')
    parser.add_argument('--score-thr', type=float, default=0.0,
                        help='draw and write only lanes scored at least this')
    parser.add_argument('--color-by', choices=('category', 'instance', 'single'),
                        default='instance', help='colours of the predicted lanes')
    parser.add_argument('--no-gt', action='store_true',
                        help='use only the camera of CAMERA_JSON: no GT lanes, no file_path')
    parser.add_argument('--height-map', help='GT height map (.npy of the data set) of the frame: '
                        'adds the GT height and error panels')
    parser.add_argument('--seed', type=int, default=0,
                        help='random seed of the weights when no CHECKPOINT is given')
    parser.add_argument('--show', action='store_true', help='also open a window')
    return parser.parse_args(argv)


def read_camera(path: str) -> dict:
    """``intrinsic``, ``extrinsic`` and (if present) ``file_path`` / lanes of CAMERA_JSON."""
    if not osp.isfile(path):
        raise FileNotFoundError(f'{path}: camera JSON does not exist')
    try:
        with open(path, encoding='utf-8') as handle:
            content = json.load(handle)
    except json.JSONDecodeError as err:
        raise ValueError(f'{path}: not valid JSON ({err})') from None
    if not isinstance(content, dict):
        raise ValueError(f'{path}: the top level must be a JSON object')
    for field in ('intrinsic', 'extrinsic'):
        if field not in content:
            raise ValueError(f'{path}: missing field "{field}"')
    return content


def gt_lanes(path: str, camera: dict):
    """GT lanes in the ground frame when CAMERA_JSON is an OpenLane annotation, else None."""
    if 'lane_lines' not in camera or 'file_path' not in camera:
        return None
    from mmengine.structures import InstanceData

    from projects.HSDF_Lane.hsdf_lane.evaluation.functional import load_gt_frame
    frame = load_gt_frame(path)
    return InstanceData(points=[np.asarray(p, np.float32) for p in frame.lanes],
                        labels=np.asarray(frame.categories, np.int64))


def gt_height_map(path: str, cfg, bev_grid: dict):
    """The GT height map of ``path`` on the model grid, read by the config's loader."""
    from mmengine.structures import PixelData

    from projects.HSDF_Lane.hsdf_lane.datasets.transforms import LoadLaneHeightMap
    loader = dict(bev_grid=bev_grid)
    for split in ('test_dataloader', 'val_dataloader'):
        for step in cfg.get(split, {}).get('dataset', {}).get('pipeline', []):
            if step.get('type') == 'LoadLaneHeightMap':
                loader = {k: v for k, v in step.items() if k != 'type'}
                break
        if len(loader) > 1:
            break
    loader['bev_grid'] = bev_grid
    maps = LoadLaneHeightMap(**loader).load(path)
    return PixelData(height=maps['height'], mask=maps['mask'])


def main(argv=None) -> dict:
    args = parse_args(argv)
    import mmcv

    from projects.HSDF_Lane.hsdf_lane.apis import inference_lane3d, init_lane_model
    from projects.HSDF_Lane.hsdf_lane.evaluation.functional import write_pred_frame
    from projects.HSDF_Lane.hsdf_lane.visualization import Lane3DLocalVisualizer
    camera = read_camera(args.camera_json)
    if args.no_gt:
        camera = dict(intrinsic=camera['intrinsic'], extrinsic=camera['extrinsic'])
    if args.checkpoint is None:
        from mmengine.runner import set_random_seed
        set_random_seed(args.seed)
    model = init_lane_model(args.config, args.checkpoint, device=args.device)
    sample = inference_lane3d(model, args.image, camera['intrinsic'], camera['extrinsic'],
                              camera_convention=args.camera_convention,
                              file_path=camera.get('file_path'))
    gt = gt_lanes(args.camera_json, camera)
    if gt is not None:
        sample.gt_lanes_3d = gt
    if args.height_map:
        sample.gt_height_map = gt_height_map(args.height_map, model.cfg, model.bev_grid)
    lanes = sample.pred_lanes_3d
    keep = np.asarray(lanes.scores).reshape(-1) >= args.score_thr if 'scores' in lanes else \
        np.ones(len(lanes.points), bool)
    points = [np.asarray(p, np.float64) for p, k in zip(lanes.points, keep) if k]
    labels = [int(c) for c, k in zip(np.asarray(lanes.labels).reshape(-1), keep) if k]
    os.makedirs(args.out_dir, exist_ok=True)
    json_file = write_pred_frame(osp.join(args.out_dir, 'predictions'),
                                 sample.metainfo['file_path'], points, labels)
    visualizer = Lane3DLocalVisualizer(name='lane3d_demo', bev_grid=model.bev_grid,
                                       color_by=args.color_by)
    figure = osp.join(args.out_dir, osp.splitext(osp.basename(args.image))[0] + '.png')
    image = mmcv.imread(args.image, channel_order='rgb')
    visualizer.add_datasample('lane3d_demo', image, sample, show=args.show, out_file=figure,
                              pred_score_thr=args.score_thr)
    print(f'{len(points)} lanes; figure: {figure}; prediction JSON: {json_file}')
    return dict(figure=figure, prediction=json_file, sample=sample)


if __name__ == '__main__':
    main()
