"""The protocol's version number, kept in its own module so both sides can import it cheaply.

Every message carries it in its ``protocol`` field. Receivers reject any other value (see
README.md, "Versioning"): a mismatch is a deployment error that must be loud, not a silent
partial understanding. Bump it for any change that an existing peer would misread; adding an
optional field that old peers may ignore does not need a bump.
"""

from __future__ import annotations

PROTOCOL_VERSION: int = 1
