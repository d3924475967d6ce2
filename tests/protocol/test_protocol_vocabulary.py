"""The cue vocabulary is written once (protocol/vocabulary.py) and everything reads it: the
schema, the simulator's detectors and observation, the reward, the suite."""

from __future__ import annotations

import subprocess
import sys
import typing

from protocol import messages, vocabulary
from protocol.vocabulary import (
    CUE_COSTS,
    CUE_SPECS,
    CUES,
    EVENT_CUE_ORDER,
    OUTCOMES,
    TERMINAL_CUES,
    VIOLATION_CUES,
)


def test_version_1_words() -> None:
    assert CUES == ("speed", "proximity", "collision", "start", "goal", "timeout")
    assert VIOLATION_CUES == ("speed", "proximity")
    assert TERMINAL_CUES == ("collision", "goal", "timeout")
    assert OUTCOMES == ("collision", "goal", "timeout", "aborted")
    assert EVENT_CUE_ORDER == ("start", "speed", "proximity", "collision", "goal", "timeout")
    assert CUE_COSTS == {"speed": 5.0, "proximity": 20.0, "collision": 75.0}
    assert all(spec.meaning for spec in CUE_SPECS)


def test_the_schema_reads_the_vocabulary() -> None:
    hints = typing.get_type_hints(messages.Intervention, include_extras=True)
    assert set(typing.get_args(vocabulary.Cue)) == set(CUES)
    assert "Literal" in repr(hints["cues"]) and "outcome" in hints


def test_the_reward_reads_the_costs() -> None:
    from manager_agent.learning.reward import RewardConfig

    assert dict(RewardConfig().costs) == CUE_COSTS


def test_the_simulator_detects_exactly_the_vocabulary() -> None:
    from sim_server.constraints import TERMINALS, VIOLATIONS

    assert tuple(VIOLATIONS) == VIOLATION_CUES and tuple(TERMINALS) == TERMINAL_CUES


def test_a_declared_cue_without_a_detector_is_refused_at_import() -> None:
    code = (
        "import protocol, protocol.vocabulary as v\n"
        "protocol.VIOLATION_CUES = v.VIOLATION_CUES = (*v.VIOLATION_CUES, 'lane')\n"
        "import sim_server.constraints\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode != 0
    assert "do not match the vocabulary" in proc.stderr and "'lane'" in proc.stderr


def test_the_observation_has_one_flag_per_cue_in_vocabulary_order() -> None:
    from sim_server.episodes import Scenario, load_scenario
    from sim_server.teams import load_team
    from sim_server.wire import hello_for

    hello = hello_for("sim-x", load_team("night1_colorblind1"), Scenario(load_scenario(None)))
    flags = [n.removeprefix("cue.") for n in hello.obs_names if n.startswith("cue.")]
    assert tuple(flags) == CUES and hello.cues == CUES
