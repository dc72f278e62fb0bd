"""What an evaluation found: :class:`Basin`, the starts each member's policy and the reference
held, and its summary fields (framework/control/evaluation.py runs the closed loops)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from framework.control.closed_loops import Outcome
from framework.evaluation_starts import TestStarts
from framework.outputs import quantiles


@dataclass
class Basin:
    """Which test starts each member's policy (and the reference controller) held."""

    starts: TestStarts
    members: Outcome
    """[B, S] each."""
    ref: Outcome | None
    """[S] each; None if the robot has no reference controller."""
    reference: str
    """The reference's name in summary.json: lqr, or reference (the energy swing-up)."""
    kicks: list[float]
    seconds: float
    """The horizon simulated: steps × dt."""
    steps: int
    settle_fraction: float
    goal_seconds: float | None = None
    """A goal task's time by which a start must be in the goal region for good."""
    tested: torch.Tensor | None = None
    """[B, S] bool: the starts each member was tested from (its own sample where B × S is
    large: ``eval.starts_per_member``); None: every member from every start. An untested
    start is not held, and its reach and torque are NaN."""

    def _mean(self, x: torch.Tensor, over: torch.Tensor) -> torch.Tensor:
        """[B] each member's mean of x [B, S] over the starts ``over`` [S] it was tested from
        (NaN for a member tested from none of them)."""
        if self.tested is None:
            return x[:, over].double().mean(-1)
        m = self.tested & over
        return torch.where(m, x.double(), 0.0).sum(-1) / m.sum(-1)

    @property
    def starts_per_member(self) -> int:
        """Box starts each member was tested from."""
        box = int(self.starts.in_box.sum())
        return box if self.tested is None else int((self.tested[0] & self.starts.in_box).sum())

    @property
    def held(self) -> torch.Tensor:
        """[B, S] bool."""
        return self.members.held

    @property
    def settled(self) -> torch.Tensor:
        """[B, S] bool."""
        return self.members.settled

    @property
    def held_lqr(self) -> torch.Tensor | None:
        """[S] bool, the reference's (the LQR's on a balance task)."""
        return None if self.ref is None else self.ref.held

    @property
    def basin(self) -> torch.Tensor:
        """[B] fraction of the box's starts (each member's tested ones) held."""
        return self._mean(self.held, self.starts.in_box)

    @property
    def basin_lqr(self) -> float | None:
        """Fraction of the box's starts the LQR holds."""
        if self.held_lqr is None:
            return None
        return float(self.held_lqr[self.starts.in_box].double().mean())

    @property
    def basin_vs_lqr(self) -> torch.Tensor | None:
        """[B] fraction of the LQR-held box starts (each member's tested ones) that the policy
        holds (None: no LQR, or it holds none; NaN for a member tested from none of them)."""
        if self.held_lqr is None:
            return None
        ref = self.held_lqr & self.starts.in_box
        if not ref.any():
            return None
        return self._mean(self.held, ref)

    @property
    def basin_settled(self) -> torch.Tensor:
        """[B] fraction of the box's starts (each member's tested ones) held and settled."""
        return self._mean(self.settled, self.starts.in_box)

    @property
    def basin_settled_lqr(self) -> float | None:
        """Fraction of the box's starts the reference holds and settles."""
        if self.ref is None:
            return None
        return float(self.ref.settled[self.starts.in_box].double().mean())

    def time_to_goal(self, outcome: Outcome) -> torch.Tensor:
        """[...] the median time to the goal over the held box starts (NaN: none held)."""
        reach = outcome.reach[..., self.starts.in_box]
        return reach.nanmedian(-1).values

    def torque(self, outcome: Outcome) -> torch.Tensor:
        """[...] mean |u| over the box's starts (each member's tested ones)."""
        if outcome is self.members:
            return self._mean(outcome.torque, self.starts.in_box)
        return outcome.torque[..., self.starts.in_box].mean(-1)

    def kick_recovered(self, held: torch.Tensor) -> torch.Tensor:
        """[..., K] bool: every start of kick k (both signs, every joint) held."""
        cols = [held[..., self.starts.kick == k].all(-1) for k in self.kicks]
        return torch.stack(cols, -1) if cols else held[..., :0]

    def summary(self) -> dict:
        """The summary.json fields of the evaluation."""
        vs, ref = self.basin_vs_lqr, self.reference
        kicks = self.kick_recovered(self.held)
        out = {
            "eval_seconds": self.seconds,
            "eval_steps": self.steps,
            "eval_starts": int(self.starts.in_box.sum()),
            "eval_starts_per_member": self.starts_per_member,
            "eval_box_low": self.starts.box_low.tolist(),
            "eval_box_high": self.starts.box_high.tolist(),
            "eval_reference": ref,
            **per_member(self.basin, "basin"),
            f"basin_{ref}": self.basin_lqr,
            **(per_member(vs, f"basin_vs_{ref}") if vs is not None else {f"basin_vs_{ref}": None}),
            "eval_settle_fraction": self.settle_fraction,
            **per_member(self.basin_settled, "basin_settled"),
            f"basin_settled_{ref}": self.basin_settled_lqr,
            **per_member(self.torque(self.members), "torque"),
            f"torque_{ref}": None if self.ref is None else float(self.torque(self.ref)),
            "eval_kicks": list(self.kicks),
            "kick_recovered": kicks.tolist(),
            "kick_recovered_rate": kicks.double().mean(0).tolist(),
        }
        if self.goal_seconds is not None:
            reach = [None if t != t else t for t in self.time_to_goal(self.members).tolist()]
            out["eval_goal_seconds"] = self.goal_seconds
            out["time_to_goal"] = reach
            some = [t for t in reach if t is not None]  # members that held a start
            out.update(quantiles(some, "time_to_goal") if some else
                       {f"time_to_goal_{k}": None for k in ("median", "q10", "q90")})  # fmt: skip
            if self.ref is not None:
                t = float(self.time_to_goal(self.ref))
                out[f"time_to_goal_{ref}"] = None if t != t else t
        if self.ref is not None:
            out[f"kick_recovered_{ref}"] = self.kick_recovered(self.ref.held).tolist()
        return out


def per_member(values: torch.Tensor, name: str) -> dict:
    """``name``: the [B] values as a list (None for NaN: a member tested from none of the
    starts it is the fraction of), and their quantiles over the others (None if none)."""
    listed = [None if x != x else x for x in values.tolist()]
    some = [x for x in listed if x is not None]
    q = quantiles(some, name) if some else {f"{name}_{k}": None for k in ("median", "q10", "q90")}
    return {name: listed, **q}
