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

The Runner's log goes to ``--work-dir`` (default: a temporary folder, removed at the end).
"""
import argparse
import copy
import json
import tempfile
from typing import Dict, List, Optional


VARIANTS = ('pred', 'gt_embedding', 'gt_seg', 'gt_height', 'gt_seg_embedding', 'gt_all')
REPORTED = ('F1', 'recall', 'precision', 'x_error_close', 'x_error_far', 'z_error_close',
            'z_error_far')
#: Pipeline steps that are not needed for the BEV targets (and would randomise them).
SKIPPED_STEPS = ('LanePhotoMetricAug', 'GenerateImageLaneTargets')
_LOGIT = 10.0  # |logit| of a swapped-in GT segmentation
_EMBEDDING_SCALE = 20.0  # distance between two GT lane codes (> any clustering margin)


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


def swapped_outputs(outputs: Dict, samples: List, variant: str) -> Dict:
    """The BEV maps of a batch with the maps ``variant`` names replaced by GT.

    Args:
        outputs (dict[str, Tensor]): ``seg``, ``embedding``, ``offset``, ``height``
            (B, k, H, W) model outputs.
        samples (list[LaneDataSample]): with ``gt_bev_targets`` and ``gt_height_map``.
        variant (str): one of :data:`VARIANTS`.

    Returns:
        dict[str, Tensor]: the four maps, as the post-processor takes them.
    """
    import torch
    import torch.nn.functional as F
    maps = {key: outputs[key] for key in ('seg', 'embedding', 'offset', 'height')}
    targets = [sample.gt_bev_targets for sample in samples]
    if variant in ('gt_embedding', 'gt_seg_embedding', 'gt_all'):
        instance = torch.stack([t.instance for t in targets]).long()[:, 0]
        codes = F.one_hot(instance, int(instance.max()) + 1).permute(0, 3, 1, 2).float()
        maps['embedding'] = codes * _EMBEDDING_SCALE
    if variant in ('gt_seg', 'gt_seg_embedding', 'gt_all'):
        seg = torch.stack([t.seg for t in targets]).float()
        offset = torch.stack([t.offset for t in targets]).float()
        maps['seg'] = (2.0 * seg - 1.0) * _LOGIT
        maps['offset'] = torch.where(seg > 0, torch.logit(offset.clamp(1e-4, 1 - 1e-4)),
                                     maps['offset'])
    if variant in ('gt_height', 'gt_all'):
        height = torch.stack([s.gt_height_map.height for s in samples]).float()
        maps['height'] = height.reshape(maps['height'].shape)
    return maps


def swap_gt_outputs(cfg,
                    checkpoint: str,
                    num_frames: int = 0,
                    work_dir: Optional[str] = None) -> Dict[str, Dict]:
    """Score ``checkpoint`` on the validation split of ``cfg`` once per variant.

    Args:
        cfg (Config): the training config.
        checkpoint (str): checkpoint file.
        num_frames (int): only the first N frames (0: all).
        work_dir (str, optional): the Runner's work dir; a temporary folder (removed) when None.

    Returns:
        dict[str, dict[str, float]]: per variant of :data:`VARIANTS`, the metrics in
        :data:`REPORTED`.
    """
    if work_dir is None:
        with tempfile.TemporaryDirectory(prefix='swap_gt_outputs_') as folder:
            return swap_gt_outputs(cfg, checkpoint, num_frames, folder)
    import torch
    from mmengine.runner import Runner, load_checkpoint

    from projects.HSDF_Lane.hsdf_lane.registry import METRICS
    cfg = copy.deepcopy(cfg)
    cfg.work_dir = work_dir
    cfg.log_level = 'WARNING'
    dataset = cfg.val_dataloader.dataset
    dataset.pipeline = [step for step in cfg.train_pipeline if step['type'] not in SKIPPED_STEPS]
    if num_frames:
        dataset.indices = num_frames
    runner = Runner.from_cfg(cfg)
    model = runner.model
    load_checkpoint(model, checkpoint, map_location='cpu', logger='silent')
    model.eval()
    metrics = {}
    for variant in VARIANTS:
        metrics[variant] = METRICS.build(copy.deepcopy(cfg.val_evaluator[0]))
        metrics[variant].dataset_meta = runner.val_dataloader.dataset.metainfo
    with torch.no_grad():
        for batch in runner.val_dataloader:
            data = model.data_preprocessor(batch, False)
            outputs = model(data['inputs'], data['data_samples'], mode='tensor')
            for variant, metric in metrics.items():
                lanes = model.post_processor(swapped_outputs(outputs, data['data_samples'],
                                                             variant))
                scored = []
                for sample, sample_lanes in zip(data['data_samples'], lanes):
                    sample = sample.clone()
                    sample.pred_lanes_3d = sample_lanes
                    scored.append(sample.to_dict())
                metric.process([], scored)
    table = {}
    for variant, metric in metrics.items():
        result = metric.compute_metrics(metric.results)
        table[variant] = {key: float(result[key]) for key in REPORTED}
    return table


def main() -> None:
    args = parse_args()
    from projects.HSDF_Lane.hsdf_lane_core.tool_config import load_config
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
