"""The wire contract between ``sim_server`` and ``manager_agent``: messages, keys, links.

Imports neither the simulator nor torch: a manager can be written with this package alone
(see ``protocol/examples/minimal_manager.py``) or, in another language, from README.md.
"""

from protocol.errors import CODES, ProtocolError
from protocol.keys import DEFAULT_PREFIX, KeySpace, is_key_safe
from protocol.links import (
    Handler,
    LinkClosedError,
    ManagerLink,
    ManagerStats,
    NoManagerError,
    SimulatorLink,
    SimulatorStats,
)
from protocol.messages import (
    ASKING_RULES,
    CUES,
    MAX_PAYLOAD_BYTES,
    MESSAGE_TYPES,
    OUTCOMES,
    TERMINAL_CUES,
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
    Message,
    check_delegation_against_hello,
    check_event_against_hello,
    decode,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
    encode,
    make_hello,
)
from protocol.transport import TransportConfig, open_session
from protocol.version import PROTOCOL_VERSION

__all__ = [
    "ASKING_RULES",
    "CODES",
    "CUES",
    "DEFAULT_PREFIX",
    "MAX_PAYLOAD_BYTES",
    "MESSAGE_TYPES",
    "OUTCOMES",
    "PROTOCOL_VERSION",
    "TERMINAL_CUES",
    "Delegation",
    "ErrorMessage",
    "Handler",
    "Hello",
    "Intervention",
    "KeySpace",
    "LinkClosedError",
    "ManagerLink",
    "ManagerStats",
    "Message",
    "NoManagerError",
    "ProtocolError",
    "SimulatorLink",
    "SimulatorStats",
    "TransportConfig",
    "check_delegation_against_hello",
    "check_event_against_hello",
    "decode",
    "decode_delegation",
    "decode_error",
    "decode_hello",
    "decode_intervention",
    "encode",
    "is_key_safe",
    "make_hello",
    "open_session",
]
