"""Domain errors of origami_arm_vs.

The core raises only these (plus ``TypeError`` for programming mistakes); each message says what
was wrong and what the user can do about it. Nodes catch :class:`OrigamiArmError`, log the message
and keep running — a user mistake never becomes a traceback.
"""


class OrigamiArmError(Exception):
    """Base class of every error the package raises on purpose."""


class InvalidInputError(OrigamiArmError, ValueError):
    """A number or message that cannot be used: non-finite, wrong shape, out of its domain."""


class DegenerateGeometryError(InvalidInputError):
    """Geometry with no unique answer, e.g. an arc whose base and tip coincide."""


class UnreachableGoalError(OrigamiArmError):
    """The image-space IK found no shape that reaches the goal within the limits.

    ``reason`` is one of :data:`UnreachableGoalError.REASONS`, so a caller (the reference node,
    the click tool) can show it without parsing the message.
    """

    REASONS = ("too_far", "too_close", "bending_limit", "blocked_by_obstacle", "invalid_goal")

    def __init__(self, reason: str, message: str):
        if reason not in self.REASONS:
            raise ValueError(f"unknown reason {reason!r}")
        super().__init__(message)
        self.reason = reason


class ConfigurationError(OrigamiArmError, ValueError):
    """A parameter or scenario file that is missing, inconsistent or out of range."""


class CalibrationError(OrigamiArmError):
    """A needed calibration is missing or malformed (the tip offset, a camera calibration file)."""


class ProtocolError(OrigamiArmError):
    """A message or frame that does not follow a wire or topic contract."""


class CaptureError(OrigamiArmError):
    """A camera source that cannot be opened or delivers no frames (the message names it)."""
