# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""A tiny mmengine Runner setup shared by the compat tests (and run under torchrun by them)."""
import argparse
import json
import os

import torch
from mmengine.model import BaseModel
from mmengine.runner import Runner
from torch.utils.data import Dataset

import projects.HSDF_Lane.hsdf_lane  # noqa: F401  (applies the mmengine compat fixes)


class TinyRegression(BaseModel):
    """y = w x + b fitted with MSE."""

    def __init__(self):
        super().__init__()
        self.linear = torch.nn.Linear(2, 1)
        torch.nn.init.constant_(self.linear.weight, 0.5)
        torch.nn.init.constant_(self.linear.bias, 0.0)

    def forward(self, inputs, targets, mode='tensor'):
        pred = self.linear(torch.stack(inputs) if isinstance(inputs, list) else inputs)
        if mode == 'loss':
            target = torch.stack(targets) if isinstance(targets, list) else targets
            return dict(loss=((pred - target)**2).mean())
        return pred


class TinyData(Dataset):
    """16 fixed samples of y = 2 x0 - x1 + 0.5."""

    def __init__(self):
        gen = torch.Generator().manual_seed(0)
        self.x = torch.randn(16, 2, generator=gen)
        self.y = (2 * self.x[:, :1] - self.x[:, 1:] + 0.5)

    def __len__(self):
        return len(self.x)

    def __getitem__(self, index):
        return dict(inputs=self.x[index], targets=self.y[index])


def build_runner(work_dir, max_iters, launcher='none', **kwargs):
    """A Runner training TinyRegression for `max_iters` iterations (checkpoint every 2)."""
    return Runner(
        model=TinyRegression(),
        work_dir=work_dir,
        train_dataloader=dict(dataset=TinyData(), sampler=dict(type='DefaultSampler',
                                                               shuffle=False),
                              batch_size=4, num_workers=0),
        optim_wrapper=dict(optimizer=dict(type='SGD', lr=0.1, momentum=0.9)),
        train_cfg=dict(by_epoch=False, max_iters=max_iters),
        default_hooks=dict(checkpoint=dict(type='CheckpointHook', interval=2, by_epoch=False),
                           logger=dict(type='LoggerHook', interval=1)),
        launcher=launcher,
        env_cfg=dict(dist_cfg=dict(backend='gloo')),
        default_scope='mmdet3d',
        **kwargs)


def main():
    """Entry point for torchrun: train, then rank 0 writes the final weights as JSON."""
    parser = argparse.ArgumentParser()
    parser.add_argument('work_dir')
    args = parser.parse_args()
    runner = build_runner(args.work_dir, max_iters=4, launcher='pytorch')
    runner.train()
    if int(os.environ['RANK']) == 0:
        model = runner.model.module
        with open(os.path.join(args.work_dir, 'result.json'), 'w') as f:
            json.dump(dict(weight=model.linear.weight.flatten().tolist(),
                           world_size=int(os.environ['WORLD_SIZE']),
                           wrapper=type(runner.model).__name__), f)
    # Both ranks leave together and close gloo before the interpreter exits: a rank that
    # exits while the other still uses the group can die with "terminate called without an
    # active exception" (SIGABRT; about 1 run in 12 here before this).
    torch.distributed.barrier()
    torch.distributed.destroy_process_group()


if __name__ == '__main__':
    main()
