# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Draw the GT of a dataset split (lanes on the network input, BEV, 3D, height map), no model.

Every frame goes through the config's pipeline (so the picture shows what training sees: the
resized image, the resized K, the GT height map on the model's grid) and is drawn with
:class:`Lane3DLocalVisualizer` into ``OUTPUT_DIR/<split>/<segment>/<timestamp>.png``.

Usage:
    python tools/misc/browse_dataset.py CONFIG --output-dir DIR [--split train|val|test]
        [--num-frames N] [--interval K] [--data-root DIR] [--cfg-options ...]

The config is loaded as tools/train.py loads it (``hsdf_lane_core/tool_config.py:load_config``),
so ``--data-root`` points every loader at another copy of the data.
"""
import argparse
import os
import os.path as osp


from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_io import frame_key
from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, load_config


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Draw the GT of a dataset split')
    parser.add_argument('config', help='config file path')
    parser.add_argument('--output-dir', required=True, help='where the PNGs go')
    parser.add_argument('--split', choices=('train', 'val', 'test'), default='train')
    parser.add_argument('--num-frames', type=int, default=20, help='frames to draw (0: all)')
    parser.add_argument('--interval', type=int, default=1, help='draw every K-th frame')
    add_config_args(parser)
    return parser.parse_args(argv)


def main(argv=None) -> list:
    args = parse_args(argv)
    cfg = load_config(args)
    # mmengine and the plugin (torch) load here, after the arguments
    from mmengine.registry import init_default_scope
    from mmengine.utils import ProgressBar

    from projects.HSDF_Lane.hsdf_lane.registry import DATASETS
    from projects.HSDF_Lane.hsdf_lane.visualization import Lane3DLocalVisualizer
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))

    dataset = DATASETS.build(cfg[f'{args.split}_dataloader'].dataset)
    visualizer = Lane3DLocalVisualizer(name='browse_dataset', bev_grid=cfg.model.bev_grid)
    indices = list(range(0, len(dataset), max(1, args.interval)))
    if args.num_frames > 0:
        indices = indices[:args.num_frames]
    written = []
    progress = ProgressBar(len(indices))
    for index in indices:
        item = dataset[index]
        sample = item['data_samples']
        image = item['inputs']['img'].numpy().transpose(1, 2, 0)[..., ::-1].copy()  # BGR->RGB
        name = frame_key(str(sample.metainfo.get('file_path', f'{index:06d}')))
        out_file = osp.join(args.output_dir, name + '.png')
        os.makedirs(osp.dirname(out_file), exist_ok=True)
        visualizer.add_datasample(name, image, sample, draw_pred=False, out_file=out_file)
        written.append(out_file)
        progress.update()
    print(f'\nwrote {len(written)} figures to {args.output_dir}')
    return written


if __name__ == '__main__':
    main()
