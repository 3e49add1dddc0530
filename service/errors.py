"""The service's errors: a code, a message and the field, the same on every transport.

REST maps them to HTTP statuses, gRPC to canonical status codes (``rest.py``,
``grpc_server.py``); the decision function raises only these.
"""

from __future__ import annotations


class ServiceError(Exception):
    code = "internal"
    http_status = 500

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.message = message
        self.field = field


class Invalid(ServiceError):
    """The request breaks a rule of the instance format (422)."""

    code = "validation_error"
    http_status = 422


class NotFound(ServiceError):
    code = "not_found"
    http_status = 404


class Conflict(ServiceError):
    """The request contradicts the warehouse's state, or reuses a request_id with another body (409)."""

    code = "conflict"
    http_status = 409


class Unauthenticated(ServiceError):
    code = "unauthenticated"
    http_status = 401


class Unavailable(ServiceError):
    """The store cannot be reached; nothing was changed (503)."""

    code = "unavailable"
    http_status = 503
