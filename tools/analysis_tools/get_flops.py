# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""MACs ("FLOPs" as the paper counts them) and parameters of any HSDF-Lane config.

The model is built from ``CONFIG`` (``model.input_size`` and ``model.bev_grid`` decide the
input); the count uses mmengine's ``get_model_complexity_info`` (its ``FlopAnalyzer``: one
fused multiply-add = one "flop", the convention of the paper's efficiency table) on
``model._forward`` (``hsdf_lane/utils/model_profiling.py``). By default
the inference graph is counted (no 2D auxiliary head, as ``predict`` runs);
``--with-aux-head`` counts the training graph. Parameters are printed in full, without the 2D
head, without ``nn.Embedding`` tables, and thop-style (what ``thop.profile`` counts: weights of
built-in torch layers, no embeddings and no bare ``nn.Parameter``), the paper's "# of Params".

Usage:
    python tools/analysis_tools/get_flops.py CONFIG [--with-aux-head] [--table]
        [--cfg-options key=value ...]

torch is imported after the arguments are parsed, so ``--help`` answers at once.
"""
import argparse

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, parse_cfg_options


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='MACs and parameters of a config')
    parser.add_argument('config', help='config file path')
    parser.add_argument('--with-aux-head', action='store_true',
                        help='count the training graph (with the 2D auxiliary head)')
    parser.add_argument('--table', action='store_true', help='print the per-module table')
    add_config_args(parser, data_root=False)
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    from projects.HSDF_Lane.hsdf_lane.utils.model_profiling import (build_model_and_inputs,
                                                                    complexity,
                                                                    parameter_counts)
    _, model, images, samples = build_model_and_inputs(args.config,
                                                       parse_cfg_options(args.cfg_options))
    info = complexity(model, images, samples, args.with_aux_head, args.table)
    params = parameter_counts(model)
    graph = 'training graph (with the 2D head)' if args.with_aux_head else \
        'inference graph (no 2D head)'
    if args.table:
        print(info['out_table'])
    print(f'config: {args.config}')
    print(f'input: 1 x 3 x {model.input_size[0]} x {model.input_size[1]}, BEV grid '
          f'{model.bev_grid}')
    print(f'MACs ("FLOPs" as in the paper), {graph}: {info["flops"] / 1e9:.3f} G')
    print(f'parameters: total {params["total"]:,}; without the 2D head {params["inference"]:,}; '
          f'without nn.Embedding {params["without_embeddings"]:,}')
    print(f'parameters thop-style (paper "# of Params"): {params["thop"]:,} with the 2D head, '
          f'{params["thop_inference"]:,} without')
    return dict(macs=int(info['flops']), params=params)


if __name__ == '__main__':
    main()
