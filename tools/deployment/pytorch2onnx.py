# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Export HSDF-Lane to ONNX and check the export with onnxruntime (docs/deployment.md).

The ONNX graph is the network of ``HSDFLane.predict`` without its post-processing, traced on
the training graph (``--inference-path exact``: on the exact inference path, equal up to float
rounding, whose gathers onnxruntime runs slower than the training graph's GridSample nodes;
docs/deployment.md has both measured). The camera geometry is computed in the graph:

* inputs ``images`` (B, 3, H, W) float32, normalised as the data preprocessor does
  (``(bgr_to_rgb(image) - mean) / std`` at the config's ``input_size``), ``intrinsic``
  (B, 3, 3) for that input size and ``ground2cam`` (B, 4, 4), both float32;
* outputs ``seg`` (B, 1, H_bev, W_bev) logits, ``embedding`` (B, D, H_bev, W_bev), ``offset``
  (B, 1, H_bev, W_bev) logits and ``height`` (B, 1, H_bev, W_bev) metres.

The dense vertical sampler and both deformable attentions run their PyTorch paths (the CUDA
kernel is never traced), which export as ONNX ``GridSample`` (opset >= 16). The clustering and
the lifting to 3D lanes stay outside the graph: they are data-dependent NumPy code, run by
``OnnxLaneDetector`` (``hsdf_lane/apis/onnx_export.py``, the module that holds the export and
the check; this file is its command line and imports torch only after parsing the arguments)
with the config's ``LanePostProcessor``.

Usage:
    python tools/deployment/pytorch2onnx.py CONFIG CHECKPOINT --out model.onnx [--opset 17]
        [--batch-size 1] [--verify] [--repeats 5] [--threads 2]
        [--inference-path training_graph|exact] [--cfg-options ...]

``--verify`` runs PyTorch and onnxruntime (CPU) on one seeded random image with a front
camera, prints every output's largest difference relative to that output's largest magnitude
(the check passes at <= 1e-4), compares the lanes of both after the same post-processing, and
prints the median latency of both.
"""
import argparse
import time

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, parse_cfg_options


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Export HSDF-Lane to ONNX')
    parser.add_argument('config')
    parser.add_argument('checkpoint')
    parser.add_argument('--out', required=True, help='output .onnx file')
    parser.add_argument('--opset', type=int, default=17)
    parser.add_argument('--batch-size', type=int, default=1)
    parser.add_argument('--verify', action='store_true',
                        help='check against PyTorch with onnxruntime and time both')
    parser.add_argument('--repeats', type=int, default=5, help='timed runs of --verify')
    parser.add_argument('--threads', type=int, default=0,
                        help='torch and onnxruntime threads (0: their defaults)')
    parser.add_argument('--inference-path', choices=('training_graph', 'exact'),
                        default='training_graph',
                        help='the network traced: the training graph (default: onnxruntime runs '
                        "its GridSample nodes faster) or predict's exact inference path (gathers); "
                        'equal up to float rounding')
    add_config_args(parser, data_root=False)
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    import torch

    from projects.HSDF_Lane.hsdf_lane.apis.onnx_export import (RELATIVE_TOLERANCE, build_model,
                                                              export_onnx, verify)
    if args.threads:
        torch.set_num_threads(args.threads)
    model, cfg = build_model(args.config, args.checkpoint, parse_cfg_options(args.cfg_options))
    start = time.perf_counter()
    export_onnx(model, args.out, args.batch_size, args.opset, args.inference_path)
    print(f'wrote {args.out} ({args.inference_path} path, opset {args.opset}, batch '
          f'{args.batch_size}, input {model.input_size[0]} x {model.input_size[1]}) in '
          f'{time.perf_counter() - start:.1f} s')
    if not args.verify:
        return
    result = verify(model, cfg, args.out, args.batch_size, args.repeats, args.threads,
                    args.inference_path)
    for name, error in result['errors'].items():
        print(f'  {name:<10} max |onnx - torch| / max |torch| = {error:.2e}')
    print(f"parity {'passed' if result['passed'] else 'FAILED'} (<= {RELATIVE_TOLERANCE:g}); "
          f"lanes after post-processing {result['lanes']}, "
          f"{'identical' if result['same_lanes'] else 'DIFFERENT'} to PyTorch's")
    print(f"latency (median of {args.repeats}, {torch.get_num_threads()} torch threads): "
          f"PyTorch ({args.inference_path} path) {result['torch_seconds'] * 1e3:.1f} ms, "
          f"onnxruntime "
          f"{result['onnx_seconds'] * 1e3:.1f} ms, NumPy post-processing "
          f"{result['post_seconds'] * 1e3:.1f} ms")
    if not result['passed']:
        raise SystemExit(1)


if __name__ == '__main__':
    main()
