# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Measuring the model: MACs, parameter counts and per-stage timing (:mod:`.model_profiling`),
and the official research model built from a user's checkout for timing and parity beside ours
(:mod:`.official_reference`). Imported by name (the tools and tests), not by the plugin's
``__init__``."""
