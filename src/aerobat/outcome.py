"""How a piece of work ends, in one typed shape, and the exit codes that follow from it.

Every command, pipeline stage and analysis ends in one of three ways (diffrax's ``RESULTS``
is the model: a member with its message, never a guess from a dict's keys):

- **ok**: it ran and its answer is yes (a design that revolves, a gain that stabilises);
- **skipped**, with its reason: it did not run, by design (a quick run leaves it out, the
  design has no reference to compare with);
- **failed**, with its message: it ran and its answer is no, or it could not reach one.

The command line maps them onto one scheme of exit codes (docs/reliability.md):

====  ======================================================================================
code  meaning
====  ======================================================================================
0     ok
1     the machine's fault: a full disk, an I/O error, an internal error
2     bad input, refused before any work (a value, a file, a limit): nothing was written
3     the work ran and its answer is no: a design check not ok, a flight that failed (a rod
      stretched, a tumble), no periodic orbit found, no stabilising gain, a mode the FDCs
      cannot move (:class:`AnswerIsNo`)
130   interrupted (Ctrl-C); 143 terminated (SIGTERM)
====  ======================================================================================
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

EXIT_OK = 0
EXIT_MACHINE_FAULT = 1  # a full disk, an I/O error: the machine's fault, not the input
EXIT_BAD_INPUT = 2  # as click's usage errors
EXIT_ANSWER_NO = 3  # the analysis ran and its answer is no
EXIT_PIPE_CLOSED = 141  # 128 + SIGPIPE: the output's reader closed it (`| head`), as the shell's


class AnswerIsNo(RuntimeError):
    """The work ran and its answer is no (exit :data:`EXIT_ANSWER_NO`): the message says what
    the answer is and the evidence for it, in one line."""


class FlightFailed(AnswerIsNo):
    """A flight inside an analysis failed (a rod stretched, the body tumbled, a loop would not
    close): the message names the flight, when and why. Not bad input: the input was valid,
    the robot it describes does not fly there."""


class NotStabilisable(AnswerIsNo):
    """No gain of the law's structure stabilises the orbit with the design's FDCs: the message
    carries the controllability evidence (PBH σ, the best |λ| reached)."""


class Status(enum.StrEnum):
    """How a piece of work ended."""

    OK = "ok"
    SKIPPED = "skipped"
    FAILED = "failed"


@dataclass(frozen=True)
class Outcome:
    """A status and, unless ok, its reason (skipped) or message (failed).

    Attributes
    ----------
    status : Status
    reason : str
        Why it was skipped or how it failed; "" when ok.
    """

    status: Status
    reason: str = ""

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))
        if self.status is not Status.OK and not self.reason:
            raise ValueError(f"an outcome {self.status.value!r} needs its reason")

    @classmethod
    def ok(cls) -> Outcome:
        return cls(Status.OK)

    @classmethod
    def skipped(cls, reason: str) -> Outcome:
        return cls(Status.SKIPPED, reason)

    @classmethod
    def failed(cls, message: str) -> Outcome:
        return cls(Status.FAILED, message)

    @property
    def is_ok(self) -> bool:
        return self.status is Status.OK

    def to_json(self) -> dict:
        return {"status": self.status.value, "reason": self.reason}

    @classmethod
    def from_json(cls, raw: dict) -> Outcome:
        """The outcome of :meth:`to_json`'s dict; a ValueError names what is malformed."""
        if not isinstance(raw, dict) or "status" not in raw:
            raise ValueError(f"an outcome needs a 'status' key; got {raw!r}")
        try:
            status = Status(raw["status"])
        except ValueError:
            raise ValueError(
                f"outcome status {raw['status']!r}: use one of "
                + ", ".join(repr(s.value) for s in Status)
            ) from None
        return cls(status, str(raw.get("reason", "")))
