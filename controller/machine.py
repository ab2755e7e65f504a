"""The session state machine: states and transitions only.

Actions live on :class:`controller.job.ScanJob` (the domain object that drives the machine),
persistence and logging in listeners (:class:`controller.recorder.SessionRecorder`). The machine
is a strict :class:`statemachine.StateMachine`: an event that is not allowed in the current state
raises, and errors in listeners propagate instead of being swallowed.

``fine_scanning`` is entered once per ROI (``roi_done`` loops on it); with several levels,
``next_level`` goes back to ``modelling``, where each ROI's fine cloud is modelled again and its
own regions are then selected and rescanned finer. ``failed`` and ``aborted`` are reachable from
every active state. A resumed session starts a new machine and passes through the completed
stages again, which then load their results from the store instead of scanning.
"""

from __future__ import annotations

from statemachine import State, StateMachine


class ScanMachine(StateMachine):
    """idle -> connecting -> coarse_scanning -> modelling -> selecting_rois -> fine_scanning ->
    merging -> done, with failed and aborted reachable from every active state."""

    idle = State(initial=True)
    connecting = State()
    coarse_scanning = State()
    modelling = State()
    selecting_rois = State()
    fine_scanning = State()
    merging = State()
    done = State(final=True)
    failed = State(final=True)
    aborted = State(final=True)

    start = idle.to(connecting)
    connected = connecting.to(coarse_scanning)
    coarse_done = coarse_scanning.to(modelling)
    modelled = modelling.to(selecting_rois)
    rois_selected = selecting_rois.to(fine_scanning)
    no_rois = selecting_rois.to(merging)
    roi_done = fine_scanning.to(fine_scanning)
    next_level = fine_scanning.to(modelling)
    fine_done = fine_scanning.to(merging)
    merged = merging.to(done)

    fail = (
        connecting.to(failed)
        | coarse_scanning.to(failed)
        | modelling.to(failed)
        | selecting_rois.to(failed)
        | fine_scanning.to(failed)
        | merging.to(failed)
    )
    abort = (
        connecting.to(aborted)
        | coarse_scanning.to(aborted)
        | modelling.to(aborted)
        | selecting_rois.to(aborted)
        | fine_scanning.to(aborted)
        | merging.to(aborted)
    )


ACTIVE_STATES: tuple[str, ...] = (
    "connecting",
    "coarse_scanning",
    "modelling",
    "selecting_rois",
    "fine_scanning",
    "merging",
)
FINAL_STATES: tuple[str, ...] = ("done", "failed", "aborted")


def mermaid_diagram() -> str:
    """The machine as mermaid ``stateDiagram-v2`` text."""
    return f"{ScanMachine():mermaid}"


def dot_diagram() -> str:
    """The machine as graphviz DOT text (rendered by ``dot``; no Python graph package needed)."""
    lines = ["digraph ScanMachine {", "  rankdir=LR;", "  node [shape=box, style=rounded];"]
    for state in ScanMachine.states:
        shape = "doublecircle" if state.final else "box"
        width = 2 if state.initial else 1
        lines.append(f"  {state.id} [shape={shape}, penwidth={width}];")
    for state in ScanMachine.states:
        for t in state.transitions:
            lines.append(f'  {t.source.id} -> {t.target.id} [label="{t.event}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"
