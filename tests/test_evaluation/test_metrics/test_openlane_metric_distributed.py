# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLaneMetric over 2 real processes (gloo on CPU) equals one process exactly."""
import socket

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from projects.HSDF_Lane.hsdf_lane.evaluation import OpenLaneMetric

NUM_FRAMES = 7


def lane(x, y_stop=100.0, z=0.0):
    y = np.arange(3.0, y_stop + 0.5)
    return np.stack([np.full_like(y, x), y, np.full_like(y, z)], axis=1)


def make_samples():
    rng = np.random.default_rng(5)
    samples = []
    for idx in range(NUM_FRAMES):
        gt = [lane(-3.5), lane(0.0), lane(3.5, 60.0)]
        pred = [lane(x + rng.normal(0, 0.3), rng.uniform(40, 100), rng.normal(0, 0.2))
                for x in (-3.5, 0.0, 3.5)[:1 + idx % 3]]
        samples.append(
            dict(file_path=f'validation/s/{idx}.jpg',
                 gt_lanes_3d=dict(points=gt, visibility=[np.ones(len(g)) for g in gt],
                                  labels=np.array([1, 2, 21])),
                 pred_lanes_3d=dict(points=pred, labels=np.array([1, 2, 20])[:len(pred)])))
    return samples


def run_rank(rank, world_size, port, queue):
    dist.init_process_group('gloo', init_method=f'tcp://127.0.0.1:{port}', rank=rank,
                            world_size=world_size)
    samples = make_samples()
    # mmengine's DefaultSampler without shuffling: pad to a multiple of the world size by
    # repeating the first frames, then take every world_size-th index.
    indices = list(range(NUM_FRAMES)) + list(range(-NUM_FRAMES % world_size))
    metric = OpenLaneMetric()
    metric.process({}, [samples[idx] for idx in indices[rank::world_size]])
    metrics = metric.evaluate(NUM_FRAMES)
    if rank == 0:
        queue.put(metrics)
    dist.barrier()
    dist.destroy_process_group()


@pytest.mark.slow
def test_two_ranks_give_the_single_process_metrics():
    single = OpenLaneMetric()
    single.process({}, make_samples())
    expected = single.evaluate(NUM_FRAMES)
    assert expected['openlane/match_count'] > 0 and expected['openlane/frames'] == NUM_FRAMES
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    context = mp.get_context('spawn')
    queue = context.Queue()
    mp.start_processes(run_rank, args=(2, port, queue), nprocs=2, join=True,
                       start_method='spawn')
    assert queue.get(timeout=30) == expected
    assert not torch.distributed.is_initialized()
