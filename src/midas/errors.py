"""Project exceptions: every error a user can meet names what was wrong and what is allowed."""


class MidasError(Exception):
    """Base class of all errors raised by the project for bad user input."""


class ConfigError(MidasError, ValueError):
    """A configuration value is out of range or a combination of values is inconsistent."""


class MapError(MidasError, ValueError):
    """A map file or road network is malformed; the message names the lane and the problem."""


class SpecError(MidasError, ValueError):
    """An episode specification is inconsistent with the map or the simulator's limits."""


class DatasetError(MidasError, ValueError):
    """A data-set file is corrupt, truncated, of the wrong version, or inconsistent with the map."""


class CheckpointError(MidasError, ValueError):
    """A checkpoint file is corrupt, of the wrong version, or does not fit the model or simulator."""


class TrainingError(MidasError):
    """Training cannot go on: the loss or the parameters became NaN or infinite (the run's last
    checkpoint, written before, is kept)."""
