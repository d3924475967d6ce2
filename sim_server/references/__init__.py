"""References that bound what delegation can do, run in-process on the replayable episode:
the lookahead (causal: knows the present, samples the future) and the oracle (clairvoyant:
knows the future draws). Neither is a manager; the suite reports managers against them."""

from sim_server.references.lookahead import LookaheadBudget, LookaheadResult, lookahead
from sim_server.references.oracle import OracleResult, oracle

__all__ = ["LookaheadBudget", "LookaheadResult", "OracleResult", "lookahead", "oracle"]
