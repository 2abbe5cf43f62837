# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The input errors of the core, shared by the evaluation and the plugin's datasets.

* :class:`LaneInputError`: anything the evaluation cannot score or read (a prediction
  file, a GT file, lanes handed to the evaluation functions ...).
* :class:`LaneDataError`: an annotation or label file that breaks the format rules of
  :mod:`..openlane_annotation` / :mod:`..apollo_jsonl`, or a data file of a frame (image,
  height map) that cannot be used. The datasets skip exactly these frames with
  ``skip_invalid``; the evaluation raises them for its GT files (a ``LaneDataError`` is a
  ``LaneInputError``, so the evaluation CLIs report both the same way).

Every message starts with the file (``file:line`` for JSONL) and names the field.
"""


class LaneInputError(ValueError):
    """Input that the evaluation cannot score (bad shape, NaN/inf, unreadable JSON ...)."""


class LaneDataError(LaneInputError):
    """A frame whose annotation or files are invalid; the message names the file and field."""


class LaneFileMissingError(LaneDataError, FileNotFoundError):
    """A file a frame (or a label file) names does not exist (also a ``FileNotFoundError``)."""
