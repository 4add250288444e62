"""Whether a run's result can be trusted as a result: it ended by itself, or by a cap the user gave.

A run ends normally when central ends it by the thesis's rules (no frontiers left, or every robot
defaulted to its start: Algorithm 7's last case), when the operator sent the team home and it got there,
or at a cap given on the command line. A scenario's
own caps are safety limits: a run that hits one did not finish. A crashed process, a vanished central,
or a missing result.json make the run a failure, whatever its figures say.
"""
from __future__ import annotations

from dataclasses import dataclass, field

# exit codes of ``relaymap run``
EXIT_OK = 0
EXIT_NO_RESULT = 1
EXIT_USAGE = 2
EXIT_ABNORMAL = 3
EXIT_INTERRUPTED = 130

# the thesis's ends, and the operator's "go home" (relaymap ctl home): the run ended as its user asked
NORMAL_ENDS = ("no frontiers left", "every robot defaulted to its start", "sent home by the operator",
               "no frontier within the team's reach", "the team's views stopped paying")
# end reason prefix -> the command-line cap that makes ending there normal
CAP_ENDS = {"sim time cap": "--max-sim-time", "iteration cap": "--max-iterations"}


@dataclass(frozen=True)
class Outcome:
    ok: bool
    problems: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"ok": self.ok, "problems": list(self.problems)}


def judge(end_reason: str | None, failed: dict[str, int], user_caps: set[str]) -> Outcome:
    """The outcome of a run that wrote a result with ``end_reason``, where ``failed`` maps each process
    that exited with an error to its exit code and ``user_caps`` holds the cap flags the user gave."""
    problems = [f"{name} exited with code {code}" for name, code in sorted(failed.items())]
    reason = end_reason or ""
    cap = next((flag for prefix, flag in CAP_ENDS.items() if reason.startswith(prefix)), None)
    if cap is not None:
        if cap not in user_caps:
            problems.append(f"the run hit the scenario's {reason} before it ended by itself "
                            f"(give {cap} for a run that is meant to stop there)")
    elif reason not in NORMAL_ENDS:
        problems.append(f"the run did not end normally: {reason or 'no end reason'}")
    return Outcome(not problems, problems)
