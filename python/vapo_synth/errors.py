"""The exceptions of the vapo-synth client (docs/http-api.md, section "Errors").

- :class:`ApiError`: the server answered a non-2xx status. It carries the JSON error body's fields
  (``{"code", "error", "field", "request_id"}``) and the HTTP status.
- :class:`ShardIntegrityError`: bytes received for a shard or file do not have the sha256 (or size) the
  server's listing gives for them.
- :class:`JobError`: a job a client waits for ended ``failed`` or ``cancelled``.
"""

from __future__ import annotations

__all__ = ["VapoError", "ApiError", "ShardIntegrityError", "JobError"]


class VapoError(Exception):
    """Base class of every exception this package raises on purpose."""


class ApiError(VapoError):
    """A non-2xx answer of the vapo-synth service.

    Attributes:
        status: the HTTP status (e.g. 401, 404, 422, 429).
        code: the stable, machine-readable ``code`` of the error body (``unauthorized``, ``not_found``,
            ``invalid``, ``too_large``, ``busy``, ...); ``None`` when the body was not the server's JSON.
        error: the ``error`` message for people (the body's text when it was not JSON).
        field: the JSON path of the field at fault (``counts.images``, ``Content-Type``, ...) or ``None``.
        request_id: the ``request_id`` of the body (equal to the ``x-request-id`` header and to the
            server's log line) or ``None``.
        method, url: the request that failed (the URL never holds a token: tokens travel in a header).
        retry_after: the ``Retry-After`` seconds of a 429/503 answer, when given.
    """

    def __init__(
        self,
        status: int,
        code: str | None,
        error: str,
        field: str | None = None,
        request_id: str | None = None,
        method: str | None = None,
        url: str | None = None,
        retry_after: float | None = None,
    ):
        self.status = status
        self.code = code
        self.error = error
        self.field = field
        self.request_id = request_id
        self.method = method
        self.url = url
        self.retry_after = retry_after
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f" {self.method} {self.url}" if self.method and self.url else ""
        field = f" (field {self.field})" if self.field else ""
        rid = f" [request {self.request_id}]" if self.request_id else ""
        return f"HTTP {self.status} {self.code or 'error'}{where}: {self.error}{field}{rid}"

    def __reduce__(self):
        # Picklable (DataLoader workers send exceptions to the main process).
        return (
            ApiError,
            (
                self.status,
                self.code,
                self.error,
                self.field,
                self.request_id,
                self.method,
                self.url,
                self.retry_after,
            ),
        )


class ShardIntegrityError(VapoError):
    """Received bytes do not match the listing's sha256 or size (a corrupt or truncated shard or file).

    Attributes:
        name: the shard's or file's name (``shard-000003.tar``, ``models_kp/obj_000001.npz``).
        expected, actual: the sha256 hex digests (or, for a size mismatch, the sizes as strings).
        url: where the bytes came from.
    """

    def __init__(self, name: str, expected: str, actual: str, url: str | None = None, what: str = "sha256"):
        self.name = name
        self.expected = expected
        self.actual = actual
        self.url = url
        self.what = what
        super().__init__(str(self))

    def __str__(self) -> str:
        src = f" from {self.url}" if self.url else ""
        return (
            f"{self.name}{src}: {self.what} mismatch, the listing says {self.expected}, "
            f"the bytes received give {self.actual}"
        )

    def __reduce__(self):
        return (ShardIntegrityError, (self.name, self.expected, self.actual, self.url, self.what))


class JobError(VapoError):
    """A job ended ``failed`` or ``cancelled`` while a client waited for it.

    Attributes: ``job_id``, ``state`` and the server's ``error`` text for the job (``None`` if none).
    """

    def __init__(self, job_id: str, state: str, error: str | None = None):
        self.job_id = job_id
        self.state = state
        self.error = error
        super().__init__(str(self))

    def __str__(self) -> str:
        detail = f": {self.error}" if self.error else ""
        return f"job {self.job_id} ended {self.state}{detail}"

    def __reduce__(self):
        return (JobError, (self.job_id, self.state, self.error))
