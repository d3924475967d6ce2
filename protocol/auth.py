"""Message authentication with a shared secret (README.md, "Security"): an optional addition
within version 1, for a fabric that others can put on.

Every message a link sends carries, as its Zenoh *attachment*, HMAC-SHA256 over the key it is
put on, a zero byte, and the payload's bytes. A link that holds the secret accepts a message
only when the attachment matches, so a peer without the secret can neither forge nor alter a
hello, event, delegation or error, nor move a valid one to another simulator's key (the key is
signed). It can still replay an unchanged message on its own key: the links already treat a
repeated (episode, seq) as a duplicate or stale. Liveliness tokens carry no attachment, so a
forged token can make a peer wait for an answer, never accept a wrong one.

Language-neutral on purpose: any Zenoh binding can compute the tag over the bytes it sends.
"""

from __future__ import annotations

import hmac
from pathlib import Path
from typing import Final

#: Shortest secret accepted: 16 bytes (128 bits).
MIN_SECRET_BYTES: Final = 16
_DIGEST: Final = "sha256"


class Signer:
    """Signs and checks the messages of one fabric's shared secret."""

    __slots__ = ("_secret",)

    def __init__(self, secret: bytes) -> None:
        if len(secret) < MIN_SECRET_BYTES:
            raise ValueError(
                f"the shared secret has {len(secret)} bytes; at least {MIN_SECRET_BYTES} needed"
            )
        self._secret = bytes(secret)

    @classmethod
    def from_file(cls, path: str | Path) -> Signer:
        """The secret in a file (surrounding whitespace ignored); one-line ValueError if not."""
        try:
            secret = Path(path).read_bytes().strip()
        except OSError as exc:
            raise ValueError(f"cannot read the shared secret {path}: {exc.strerror}") from None
        try:
            return cls(secret)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def sign(self, key: str, payload: bytes) -> bytes:
        """The tag of ``payload`` put on ``key``."""
        return hmac.digest(self._secret, key.encode() + b"\0" + payload, _DIGEST)

    def verify(self, key: str, payload: bytes, tag: bytes | None) -> bool:
        """Whether ``tag`` is the tag of ``payload`` put on ``key`` (constant time)."""
        return tag is not None and hmac.compare_digest(self.sign(key, payload), tag)


def attachment_of(sample: object) -> bytes | None:
    """A Zenoh sample's (or reply's) attachment as bytes, if it has one."""
    att = getattr(sample, "attachment", None)
    return None if att is None else att.to_bytes()


__all__ = ["MIN_SECRET_BYTES", "Signer", "attachment_of"]
