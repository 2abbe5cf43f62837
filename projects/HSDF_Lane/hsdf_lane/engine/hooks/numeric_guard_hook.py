# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneNumericGuardHook``: stop (or skip) an optimizer step whose loss or gradient is not finite."""
import logging
from typing import Any, Dict, List, Optional

import torch
from mmengine.dist import all_reduce, get_world_size
from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper
from mmengine.optim import OptimWrapper

from ...registry import HOOKS

ACTIONS = ('raise', 'skip')


def batch_file_paths(data_batch: Any) -> List[str]:
    """``file_path`` metainfo of every data sample of a batch."""
    samples = data_batch.get('data_samples') if isinstance(data_batch, dict) else None
    paths = []
    for sample in samples if isinstance(samples, (list, tuple)) else []:
        metainfo = getattr(sample, 'metainfo', None) or {}
        paths.append(str(metainfo.get('file_path', metainfo.get('img_path', '?'))))
    return paths


def non_finite_loss_terms(losses: Dict[str, Any]) -> List[str]:
    """Names of the ``loss*`` entries of a loss dict holding a NaN or inf (one device sync)."""
    names, sums = [], []
    for name, value in losses.items():
        if 'loss' not in name:
            continue
        values = value if isinstance(value, (list, tuple)) else [value]
        tensors = [v.detach().float().sum() for v in values if isinstance(v, torch.Tensor)]
        if tensors:
            names.append(name)
            sums.append(torch.stack(tensors).sum())
    if not sums:
        return []
    finite = torch.isfinite(torch.stack(sums)).cpu().tolist()
    return [name for name, ok in zip(names, finite) if not ok]


def non_finite_tensors(named: Dict[str, torch.Tensor]) -> List[str]:
    """Names of the floating-point tensors holding a NaN or inf (one device sync)."""
    items = [(name, t) for name, t in named.items()
             if isinstance(t, torch.Tensor) and t.is_floating_point() and t.numel() > 0]
    if not items:
        return []
    finite = torch.stack([torch.isfinite(t.detach()).all() for _, t in items]).cpu().tolist()
    return [name for (name, _), ok in zip(items, finite) if not ok]


@HOOKS.register_module()
class LaneNumericGuardHook(Hook):
    """Guard training against NaN / inf losses and gradients, and NaN checkpoints.

    * A forward hook on the model records every ``loss*`` term of the loss dict that is not
      finite; an optimizer step pre-hook checks the gradients. Both run before the weights are
      updated, so a bad step never reaches the model.
    * ``action='raise'`` (default) stops training with a ``FloatingPointError`` naming the
      iteration, the non-finite loss terms, the parameters with non-finite gradients and the
      files of the batch(es) since the last step. ``action='skip'`` drops the step instead
      (every gradient set to None, so AdamW leaves weights and moments untouched), logs it and
      counts it (per epoch in the log and as the scalar ``train/nonfinite_skipped_steps``);
      ``max_skips`` bounds the total. Under distributed training the decision is all-reduced,
      so every rank raises or skips together.
    * With AMP, steps the loss scaler drops for inf gradients are normal and not counted; a
      non-finite loss term is still handled as above.
    * ``before_save_checkpoint`` refuses to write a checkpoint whose weights or buffers are
      not finite (e.g. BatchNorm statistics fed a NaN), naming the tensors.

    See docs/robustness.md.

    Args:
        action (str): ``'raise'`` or ``'skip'``. Defaults to ``'raise'``.
        max_skips (int, optional): with ``'skip'``, raise once more steps than this were
            skipped in the run. Defaults to None (unbounded).
        check_grads (bool): check gradients, not only the loss terms. Defaults to True.
        max_files (int): batch files quoted in a message. Defaults to 8.
    """

    priority = 'VERY_HIGH'

    def __init__(self,
                 action: str = 'raise',
                 max_skips: Optional[int] = None,
                 check_grads: bool = True,
                 max_files: int = 8) -> None:
        if action not in ACTIONS:
            raise ValueError(f'LaneNumericGuardHook: action must be one of {ACTIONS}, got '
                             f'{action!r}')
        self.action = action
        self.max_skips = max_skips
        self.check_grads = check_grads
        self.max_files = max_files
        self.total_skipped = 0
        self.epoch_skipped = 0
        self._handles: list = []
        self._stepped = False
        self._reset_window()

    def _reset_window(self) -> None:
        """Forget the loss terms and files seen since the last optimizer step."""
        self._bad_terms: List[str] = []
        self._files: List[str] = []

    # ---------------------------------------------------------------- installation
    def before_train(self, runner) -> None:
        model = runner.model.module if is_model_wrapper(runner.model) else runner.model
        self._runner = runner
        self._param_names = {id(p): name for name, p in model.named_parameters()}
        self._handles = [model.register_forward_hook(self._check_losses, with_kwargs=True)]
        wrappers = ([runner.optim_wrapper] if isinstance(runner.optim_wrapper, OptimWrapper) else
                    list(runner.optim_wrapper.values()))
        self._handles += [w.optimizer.register_step_pre_hook(self._before_step) for w in wrappers]
        self._wrappers = wrappers
        self.total_skipped = int(runner.message_hub.get_info('nonfinite_skipped_steps', 0))

    def after_train(self, runner) -> None:
        for handle in self._handles:
            handle.remove()
        self._handles = []

    # ------------------------------------------------------------------ per step
    def before_train_epoch(self, runner) -> None:
        self.epoch_skipped = 0

    def before_train_iter(self, runner, batch_idx: int, data_batch=None) -> None:
        self._stepped = False
        self._files.extend(batch_file_paths(data_batch))

    def _check_losses(self, module, args, kwargs, output) -> None:
        """Forward hook: record the non-finite loss terms of a training forward."""
        if module.training and kwargs.get('mode') == 'loss' and isinstance(output, dict):
            self._bad_terms.extend(non_finite_loss_terms(output))

    def _before_step(self, optimizer, args, kwargs) -> None:
        """Optimizer step pre-hook: raise, or drop the step, when anything is not finite."""
        bad_grads = []
        if self.check_grads:
            grads = {
                self._param_names.get(id(p), f'param{idx}'): p.grad
                for idx, p in enumerate(p for g in optimizer.param_groups for p in g['params'])
                if p.grad is not None
            }
            bad_grads = non_finite_tensors(grads)
        if self._any_rank(bool(self._bad_terms or bad_grads)):
            self._handle(self._message(bad_grads))
            for group in optimizer.param_groups:
                for param in group['params']:
                    param.grad = None
        self._reset_window()
        self._stepped = True

    def after_train_iter(self, runner, batch_idx: int, data_batch=None, outputs=None) -> None:
        due = all(w.should_update() for w in self._wrappers)
        if due and not self._stepped:  # the AMP loss scaler dropped the step
            if self._any_rank(bool(self._bad_terms)):
                self._handle(self._message([]))
            self._reset_window()

    def after_train_epoch(self, runner) -> None:
        if self.epoch_skipped or self.action == 'skip':
            runner.logger.log(
                logging.WARNING if self.epoch_skipped else logging.INFO,
                f'Epoch {runner.epoch + 1}: {self.epoch_skipped} optimizer step(s) skipped for '
                f'non-finite values ({self.total_skipped} in this run)')
            runner.visualizer.add_scalars({'train/nonfinite_skipped_steps': self.epoch_skipped},
                                          step=runner.iter)

    def before_save_checkpoint(self, runner, checkpoint: dict) -> None:
        bad = non_finite_tensors(checkpoint.get('state_dict', {}))
        if bad:
            raise FloatingPointError(
                f'LaneNumericGuardHook: refusing to save a checkpoint at iteration {runner.iter}'
                f': {len(bad)} weight/buffer tensor(s) are not finite (e.g. {", ".join(bad[:5])})')

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _any_rank(flag: bool) -> bool:
        if get_world_size() == 1:
            return flag
        value = torch.tensor(float(flag))
        all_reduce(value, op='max')
        return bool(value.item())

    def _message(self, bad_grads: List[str]) -> str:
        runner = self._runner
        terms = ', '.join(sorted(set(self._bad_terms))) or 'none on this rank'
        grads = (f'{len(bad_grads)} parameter(s), e.g. {", ".join(bad_grads[:3])}'
                 if bad_grads else 'none on this rank' if self.check_grads else 'not checked')
        files = ', '.join(self._files[:self.max_files]) or '?'
        more = len(self._files) - self.max_files
        return (f'non-finite values at iteration {runner.iter + 1} (epoch {runner.epoch + 1}): '
                f'loss terms: {terms}; gradients: {grads}; batch files: {files}'
                + (f' (+{more} more)' if more > 0 else ''))

    def _handle(self, message: str) -> None:
        runner = self._runner
        if self.action == 'raise':
            raise FloatingPointError(
                f'LaneNumericGuardHook: {message}. Training stopped before the optimizer step, '
                'so the weights are still finite; set action="skip" to skip such steps.')
        self.total_skipped += 1
        self.epoch_skipped += 1
        runner.message_hub.update_info('nonfinite_skipped_steps', self.total_skipped)
        runner.logger.warning(f'LaneNumericGuardHook: skipped the optimizer step: {message}')
        if self.max_skips is not None and self.total_skipped > self.max_skips:
            raise FloatingPointError(f'LaneNumericGuardHook: {self.total_skipped} steps skipped, '
                                     f'more than max_skips={self.max_skips}; last: {message}')
        model = runner.model.module if is_model_wrapper(runner.model) else runner.model
        bad_buffers = non_finite_tensors(dict(model.named_buffers()))
        if bad_buffers:
            raise FloatingPointError(
                f'LaneNumericGuardHook: {message}; the step was skipped but buffers are already '
                f'non-finite ({", ".join(bad_buffers[:5])}), so training cannot continue')
