# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Draw the GT of a dataset split (lanes on the network input, BEV, 3D, height map), no model.

Every frame goes through the config's pipeline (so the picture shows what training sees: the
resized image, the resized K, the GT height map on the model's grid) and is drawn with
:class:`Lane3DLocalVisualizer` into ``OUTPUT_DIR/<split>/<segment>/<timestamp>.png``
(``hsdf_lane/visualization/browse.py``).

Usage:
    python tools/misc/browse_dataset.py CONFIG --output-dir DIR [--split train|val|test]
        [--num-frames N] [--interval K] [--data-root DIR] [--cfg-options ...]

The config is loaded as tools/train.py loads it (``hsdf_lane_core/tool_config.py:load_config``),
so ``--data-root`` points every loader at another copy of the data.
"""
import argparse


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
    from projects.HSDF_Lane.hsdf_lane.visualization.browse import browse_dataset
    return browse_dataset(cfg, args.split, args.output_dir, args.num_frames, args.interval)


if __name__ == '__main__':
    main()
