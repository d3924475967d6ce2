"""The simulator's side of the protocol: its hello and its intervention events, built from the
episode's own types. Everything that puts an episode on the wire (the sim-server program, the
in-process training harness) goes through these two functions, so they cannot drift apart."""

from __future__ import annotations

from protocol import Hello, Intervention, make_hello
from sim_server.episodes import DecisionPoint, Episode, Scenario
from sim_server.episodes.observation import ObservationBuilder
from sim_server.teams import Team


def hello_for(
    sim_id: str,
    team: Team,
    scenario: Scenario,
    asking_rule: str = "every_step",
    reply_timeout_s: float = 2.0,
    observe_detections: bool = False,
    concurrent: int = 1,
    observe_contexts: bool = True,
) -> Hello:
    """The hello of a simulator running ``team`` in ``scenario`` (the observation's layout),
    ``concurrent`` episodes at once."""
    observer = ObservationBuilder(scenario, team, observe_contexts, observe_detections)
    return make_hello(
        sim_id,
        team=team.name,
        drivers=team.driver_names,
        tasks=scenario.tasks,
        obs_names=observer.names,
        obs_units=observer.units,
        asking_rule=asking_rule,
        reply_timeout_s=reply_timeout_s,
        concurrent=concurrent,
    )


def to_event(
    sim_id: str, episode: int, ep: Episode, point: DecisionPoint, run: str | None = None
) -> Intervention:
    """The intervention event of a decision point of episode number ``episode``; ``run``: the
    simulator process's run id (its link's ``hello.run``), which binds replies to this run."""
    return Intervention(
        sim_id=sim_id,
        episode=episode,
        seed=ep.seed,
        task=ep.task,
        seq=point.seq,
        step=point.step,
        t=point.t,
        cues=point.cues,
        onsets=point.onsets,
        driver=point.driver,
        obs=point.obs,
        terminal=point.terminal,
        outcome=point.outcome,
        run=run,
    )
