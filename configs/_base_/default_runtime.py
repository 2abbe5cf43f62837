# Runtime shared by every experiment: registry scope, plugin import, hooks, loggers, seeds.
default_scope = 'mmdet3d'
custom_imports = dict(imports=['projects.HSDF_Lane.hsdf_lane'], allow_failed_imports=False)
default_hooks = dict(
    timer=dict(type='IterTimerHook'),
    logger=dict(type='LoggerHook', interval=50),
    param_scheduler=dict(type='ParamSchedulerHook'),
    # CheckpointHook with atomic saves (temp file + rename); see docs/robustness.md.
    checkpoint=dict(type='LaneCheckpointHook', interval=1, max_keep_ckpts=3),
    sampler_seed=dict(type='DistSamplerSeedHook'),
    # draws nothing unless draw=True (tools/test.py --show-dir turns it on)
    visualization=dict(type='LaneVisualizationHook'))
# LaneEpochSeedHook reseeds all RNGs per epoch so --resume continues exactly like an
# uninterrupted run; SyncBuffersHook averages BatchNorm statistics over the ranks after every
# epoch, so every rank validates the checkpoint that is saved.
# LaneNumericGuardHook stops at a non-finite loss or gradient before the step (action='skip'
# skips and counts such steps instead) and never saves a non-finite model; LaneSkippedFramesHook
# reports per epoch the frames replaced with skip_invalid=True (docs/robustness.md).
custom_hooks = [
    dict(type='LaneEpochSeedHook'),
    dict(type='SyncBuffersHook'),
    dict(type='LaneNumericGuardHook', action='raise'),
    dict(type='LaneSkippedFramesHook')
]
env_cfg = dict(
    cudnn_benchmark=False,
    mp_cfg=dict(mp_start_method='fork', opencv_num_threads=0),
    dist_cfg=dict(backend='nccl'))  # use 'gloo' for CPU-only distributed runs
# The plugin makes LaneDistributedDataParallel (CPU/gloo-safe, identical on GPUs) the Runner's
# default DDP wrapper, so no model_wrapper_cfg is needed.
vis_backends = [dict(type='LocalVisBackend'), dict(type='TensorboardVisBackend')]
visualizer = dict(type='Lane3DLocalVisualizer', vis_backends=vis_backends, name='visualizer')
log_processor = dict(type='LogProcessor', window_size=50, by_epoch=True)
log_level = 'INFO'
load_from = None
resume = False
# Set deterministic=True for bit-reproducible CPU runs (slower on GPU).
randomness = dict(seed=0, deterministic=False)
