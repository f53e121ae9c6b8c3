"""The exceptions fsto raises. Catch :class:`FstoError` for all of them."""


class FstoError(Exception):
    """Base of every error raised by fsto."""


class InvalidInputError(FstoError, ValueError):
    """An argument or document is malformed; the message names the field and the value."""


class GridTooLargeError(InvalidInputError):
    """The grid would need more memory than allowed; use a coarser resolution or raise the limit."""


class StartBlockedError(InvalidInputError):
    """The start node is occupied at t = 0, so no collision-free path can leave it."""


class SolverError(FstoError):
    """The NLP solver raised instead of returning (an internal error, reported with its message)."""


class PlanningFailedError(FstoError):
    """Raised by ``PlanResult.raise_for_status()``; ``status`` and ``result`` tell what failed."""

    def __init__(self, status: str, message: str, result: object) -> None:
        super().__init__(message)
        self.status = status
        self.result = result
