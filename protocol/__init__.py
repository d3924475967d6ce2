"""The wire contract between ``sim_server`` and ``manager_agent``, one module per section of
README.md: ``vocabulary`` (cues, outcomes, asking rules), ``messages`` (the schema),
``codec`` (bytes and errors), ``keys``, ``transport``, ``simulator_link``, ``manager_link``
(with ``fit``, ``link``, ``stats``, ``exchange``, ``instances``, ``hellos``, ``sim_record``,
``inbox``, ``auth``, ``process``, ``errors``, ``version``, ``perception`` and ``program`` beside
them).

Imports neither the simulator nor torch: a manager can be written with this package alone
(see ``protocol/examples/minimal_manager.py``) or, in another language, from README.md.
"""

from protocol.auth import Signer
from protocol.codec import (
    decode,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
    encode,
)
from protocol.errors import CODES, ProtocolError
from protocol.fit import check_delegation_against_hello, check_event_against_hello
from protocol.hellos import query_hellos
from protocol.inbox import Received
from protocol.keys import DEFAULT_PREFIX, KeySpace, is_key_safe
from protocol.link import LinkClosedError
from protocol.manager_link import Handler, ManagerLink
from protocol.messages import (
    MAX_CONCURRENT,
    MAX_PAYLOAD_BYTES,
    MESSAGE_TYPES,
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
    Message,
    make_hello,
    unit_head,
)
from protocol.process import StopSignals
from protocol.simulator_link import (
    ConcurrentChannel,
    DelegationChannel,
    NoManagerError,
    SimIdInUseError,
    SimulatorLink,
)
from protocol.stats import ManagerStats, SimulatorStats
from protocol.transport import TransportConfig, open_session
from protocol.version import PROTOCOL_VERSION
from protocol.vocabulary import (
    ASKING_RULES,
    CUE_COSTS,
    CUE_SPECS,
    CUES,
    EVENT_CUE_ORDER,
    OUTCOMES,
    TERMINAL_CUES,
    VIOLATION_CUES,
)

__all__ = [
    "ASKING_RULES",
    "CODES",
    "CUES",
    "CUE_COSTS",
    "CUE_SPECS",
    "DEFAULT_PREFIX",
    "EVENT_CUE_ORDER",
    "MAX_CONCURRENT",
    "MAX_PAYLOAD_BYTES",
    "MESSAGE_TYPES",
    "OUTCOMES",
    "PROTOCOL_VERSION",
    "TERMINAL_CUES",
    "VIOLATION_CUES",
    "ConcurrentChannel",
    "Delegation",
    "DelegationChannel",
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
    "Received",
    "Signer",
    "SimIdInUseError",
    "SimulatorLink",
    "SimulatorStats",
    "StopSignals",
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
    "query_hellos",
    "unit_head",
]
