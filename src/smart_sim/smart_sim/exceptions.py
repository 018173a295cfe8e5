"""Errors raised by the simulated arena."""

from __future__ import annotations


class SimError(Exception):
    """Base class of every error the simulator raises on purpose."""


class ScenarioError(SimError):
    """A scenario or arena YAML file is malformed; the message names file, field and reason."""


class RequestError(SimError):
    """A request to the world (HTTP or API) cannot be carried out.

    ``status`` is the HTTP status code the server answers with.
    """

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


class RobotModelError(SimError):
    """A robot description cannot be turned into a simulated robot."""
