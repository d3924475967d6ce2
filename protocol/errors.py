"""The single exception type of the wire contract.

Every rejection of received bytes raises :class:`ProtocolError`, never anything else, so that a
receiving callback needs exactly one ``except`` clause to stay alive whatever arrives. The
``code`` is machine-readable and is what goes on the wire in an ``error`` message; the message
is one line so that it fits a log line and an ``error`` message unchanged.
"""

from __future__ import annotations

from typing import Final

#: The payload is larger than the receiver's limit; it was not unpacked.
OVERSIZED: Final = "oversized"
#: The bytes are not one msgpack document whose top level is a map.
MALFORMED: Final = "malformed"
#: The ``protocol`` field is missing, not an int, or a version this side does not speak.
VERSION: Final = "version"
#: The ``type`` field is missing, unknown, or not the type expected on this key.
UNKNOWN_TYPE: Final = "unknown_type"
#: A field is missing, has the wrong type, or a value outside its domain.
FIELD: Final = "field"
#: The message's authentication tag is missing or wrong (a link with a shared secret).
AUTH: Final = "auth"

#: Every code a receiver of this version can produce.
CODES: Final = (OVERSIZED, MALFORMED, VERSION, UNKNOWN_TYPE, FIELD, AUTH)


class ProtocolError(ValueError):
    """A message was rejected (or could not be built) because it breaks the wire contract.

    Subclasses ``ValueError`` because building a message with bad values is a value error for
    the sending code, too. ``episode`` and ``seq`` are filled when they could be read from the
    rejected message, so the ``error`` reply can say which exchange it concerns.
    """

    code: str
    message: str
    episode: int | None
    seq: int | None

    def __init__(
        self, code: str, message: str, *, episode: int | None = None, seq: int | None = None
    ) -> None:
        # One line, always: the message travels in logs and in `error` messages.
        message = " ".join(message.split()) if ("\n" in message or "\r" in message) else message
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.episode = episode
        self.seq = seq

    def __reduce__(self) -> tuple[object, ...]:
        # Keyword-only arguments defeat the default pickling (multiprocessing, pytest-xdist).
        return (_rebuild, (self.code, self.message, self.episode, self.seq))


def _rebuild(code: str, message: str, episode: int | None, seq: int | None) -> ProtocolError:
    return ProtocolError(code, message, episode=episode, seq=seq)
