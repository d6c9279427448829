"""Errors a caller catches without importing the learner (torch comes with the fits)."""


class ModelFileError(ValueError):
    """A model file is unreadable or malformed; the message names the file and the field."""


class TrainingError(ValueError):
    """The training data cannot be used (no demos, unknown part, unknown feature, ...)."""
