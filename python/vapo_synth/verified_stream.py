"""The one rule every shard reader of this package checks while it streams: the bytes read must have the
size and the sha256 the listing or manifest gives. :class:`VerifyingStream` counts and hashes what its
subclass reads (``_take``) and compares at the end (``_verify``), raising
:class:`~vapo_synth.errors.ShardIntegrityError` on a mismatch, and again on any later read or
``finish()``. The server's shard stream (``streaming.VerifiedShardStream``) and object-store objects
(``cloud.VerifiedFile``) build on it.
"""

from __future__ import annotations

import hashlib
import io

from .errors import ShardIntegrityError


class VerifyingStream(io.RawIOBase):
    """A readable stream that hashes what it yields and verifies size and sha256 at its end; a subclass
    implements ``read``, calling ``_take`` on every chunk and ``_verify`` at the end."""

    def __init__(self, name: str, size: int, sha256: str, url: str):
        super().__init__()
        self.name = name
        self.size = int(size)
        self.sha256 = sha256
        self.url = url
        self._count = 0
        self._hash = hashlib.sha256()
        self._verified = False
        self._failure = None

    def readable(self) -> bool:
        return True

    def _take(self, data: bytes):
        self._hash.update(data)
        self._count += len(data)

    def _verify(self):
        if self._verified:
            return
        self._verified = True
        if self._count != self.size:
            self._failure = ShardIntegrityError(self.name, str(self.size), str(self._count), self.url, what="size")
        else:
            digest = self._hash.hexdigest()
            if digest != self.sha256:
                self._failure = ShardIntegrityError(self.name, self.sha256, digest, self.url)
        if self._failure is not None:
            raise self._failure

    def readinto(self, b) -> int:
        data = self.read(len(b))
        b[: len(data)] = data
        return len(data)

    def finish(self):
        """Reads what is left and verifies (raises ShardIntegrityError on a mismatch)."""
        while not self._verified and self._failure is None:
            self.read(1 << 20)
        if self._failure is not None:
            raise self._failure
