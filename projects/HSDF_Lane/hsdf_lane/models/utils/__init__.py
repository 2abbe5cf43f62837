# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .projection import project_to_feature

__all__ = ['project_to_feature']
