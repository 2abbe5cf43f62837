# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HSDF-Lane's torch-free core: camera frames, OpenLane / Apollo-Sim file formats, evaluation.

Everything here needs only NumPy, simdjson and msgspec (OR-Tools is imported on first use by
the lane assignment), so the evaluation CLIs and their worker processes start in a fraction
of a second. The mmdet3d plugin :mod:`projects.HSDF_Lane.hsdf_lane` builds on this package;
importing *it* registers the models and pulls in torch, mmengine and mmdet3d, while
importing this package (or any module in it) pulls in none of them. See ``docs/evaluation.md``.

This ``__init__`` deliberately imports nothing: ``bev_grid``, ``camera_frames``, ``input_errors``,
``openlane_annotation`` (the OpenLane JSON field rules), ``apollo_jsonl`` (the Gen-LaneNet
JSONL reader) and ``evaluation`` are imported by name; the datasets of the plugin use the same
rules and reader as the evaluation. ``tool_config`` holds the argument and config handling of
the command-line tools: the standard library at import (their ``--help`` stays fast), mmengine
when one of its functions reads or changes a config.
"""
