# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Which BEV output limits a checkpoint's F1? Re-score it with predicted maps swapped for GT.

The model runs once over the validation split; its BEV maps are then post-processed and scored
(the config's first ``val_evaluator``, normally OpenLaneMetric) several times, each time with
some maps replaced by the GT targets of ``GenerateBEVLaneTargets`` / ``LoadLaneHeightMap``:

* ``pred``: nothing swapped (the checkpoint's own score);
* ``gt_embedding``: GT lane identities as embeddings (one-hot x 20, far beyond any margin), so
  clustering is perfect wherever the predicted segmentation fires on a GT lane;
* ``gt_seg``: GT segmentation and, on GT lane cells, GT offsets, with the learned embedding;
* ``gt_height``: GT heights (z of every lane point, and the BEV x, y unchanged);
* ``gt_seg_embedding``: both ``gt_seg`` and ``gt_embedding`` (only heights predicted);
* ``gt_all``: every map from GT, the ceiling of the BEV representation and post-processing
  (about 0.99 F1 on the synthetic set; below 1 where lanes share cells).

A large gain from one swap names the bottleneck. The targets use the config's *training*
pipeline (without photometric augmentation and 2D targets), so they are exactly what the model
was trained against.

Usage:
    python tools/analysis_tools/swap_gt_outputs.py CONFIG CHECKPOINT [--num-frames N]
        [--data-root DIR] [--work-dir DIR] [--cfg-options ...] [--out FILE.json]

The Runner's log goes to ``--work-dir`` (default: a temporary folder, removed at the end). The
scoring is ``hsdf_lane/evaluation/gt_swap.py``.
"""
import argparse
import json

from projects.HSDF_Lane.hsdf_lane_core.tool_config import load_config


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config')
    parser.add_argument('checkpoint')
    parser.add_argument('--num-frames', type=int, help='only the first N validation frames')
    parser.add_argument('--out', help='also write the table as JSON')
    parser.add_argument('--data-root', help='data root of the loaders and metrics')
    parser.add_argument('--work-dir', help='Runner work dir (default: a temporary folder)')
    parser.add_argument('--cfg-options', nargs='+', metavar='KEY=VALUE',
                        help='override settings in the config')
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    from projects.HSDF_Lane.hsdf_lane.evaluation.gt_swap import REPORTED, swap_gt_outputs
    work_dir = args.work_dir
    cfg = load_config(argparse.Namespace(config=args.config, launcher='none', local_rank=0,
                                         cfg_options=args.cfg_options, work_dir=work_dir,
                                         data_root=args.data_root))
    table = swap_gt_outputs(cfg, args.checkpoint, args.num_frames or 0, work_dir)
    print(f'{"variant":<18}' + ''.join(f'{key:>15}' for key in REPORTED))
    for variant, row in table.items():
        print(f'{variant:<18}' + ''.join(f'{row[key]:>15.4f}' for key in REPORTED))
    if args.out:
        with open(args.out, 'w') as handle:
            json.dump(table, handle, indent=2)


if __name__ == '__main__':
    main()
