# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Re-score a checkpoint with some of its BEV maps swapped for the GT targets, to see which
output limits its F1 (``tools/analysis_tools/swap_gt_outputs.py`` is the command line and says
what each variant swaps)."""
import copy
import tempfile
from typing import Dict, List, Optional

import torch
import torch.nn.functional as F
from mmengine.runner import Runner, load_checkpoint

from ..registry import METRICS

VARIANTS = ('pred', 'gt_embedding', 'gt_seg', 'gt_height', 'gt_seg_embedding', 'gt_all')
REPORTED = ('F1', 'recall', 'precision', 'x_error_close', 'x_error_far', 'z_error_close',
            'z_error_far')
#: Pipeline steps that are not needed for the BEV targets (and would randomise them).
SKIPPED_STEPS = ('LanePhotoMetricAug', 'GenerateImageLaneTargets')
_LOGIT = 10.0  # |logit| of a swapped-in GT segmentation
_EMBEDDING_SCALE = 20.0  # distance between two GT lane codes (> any clustering margin)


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
