"""The rules of a bin that is not reset between grasps (a *sequential* bin).

One home for what both ``grasplog record --bin sequential`` and ``grasplog run --bin
sequential`` do between two grasps: every marker a grasp carried out of the bin is set
aside (it is in the hand, or fell beside the bin), the ones that dropped back stay where
they came to rest, and the bin is refilled with one of the session's settled bins when
the refill rule says so.  The abort paper's Sec. IV assumes attempts independent; a
sequential bin is the setting where they are not.

The refill rule (:class:`RefillRule`) is a recorded parameter of a session or run:

* ``below:S`` -- refill once fewer than ``S`` x n_markers markers are left (``below:0.6``,
  the default, is what the live loop always did: an operator topping the bin up when it
  looks low, as the paper's bin was refilled by hand);
* ``every:K`` -- refill after every ``K`` grasps, however many markers are left (a bin
  emptied on a schedule; ``every:1`` starts each grasp from a settled bin).

Light on purpose (standard library and :mod:`grasplog.schemas.ground` at import), so
``grasplog record --help`` shows the choices without numpy or MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

from grasplog.schemas.ground.errors import ConfigError

BIN_MODES = ("fresh", "sequential")
REFILL_KINDS = ("below", "every")
DEFAULT_REFILL = "below:0.6"
#: stream tags of the bin's random draws: the first fill of a chain and every refill
FIRST_FILL_TAG = 0x8E
REFILL_TAG = 0x8F


@dataclass(frozen=True)
class RefillRule:
    """When a sequential bin is refilled: ``kind`` ``"below"`` (share ``value`` of the
    markers) or ``"every"`` (``value`` grasps)."""

    kind: str = "below"
    value: float = 0.6

    def __post_init__(self) -> None:
        if self.kind not in REFILL_KINDS:
            raise ConfigError(
                "refill", f"must be below:SHARE or every:K, e.g. {DEFAULT_REFILL} or every:10"
            )
        if self.kind == "below" and not 0 < self.value <= 1:
            raise ConfigError("refill", f"below:SHARE needs 0 < SHARE <= 1 (got {self.value})")
        if self.kind == "every" and (self.value != int(self.value) or self.value < 1):
            raise ConfigError("refill", f"every:K needs a whole K >= 1 (got {self.value:g})")

    @classmethod
    def parse(cls, text: str) -> RefillRule:
        """``"below:0.6"`` or ``"every:10"``."""
        kind, _, value = str(text).partition(":")
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(
                "refill", f"must be below:SHARE or every:K, e.g. {DEFAULT_REFILL} (got {text!r})"
            ) from None
        kind = kind.strip()
        whole = kind == "every" and number == int(number)
        return cls(kind, int(number) if whole else number)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "value": self.value}

    @classmethod
    def from_dict(cls, d: dict | None) -> RefillRule:
        return cls() if d is None else cls(d["kind"], d["value"])

    def __str__(self) -> str:
        return f"{self.kind}:{self.value:g}"

    def due(self, markers_left: int, since_refill: int, n_markers: int) -> bool:
        """Refill now? ``markers_left`` in the bin after ``since_refill`` grasps since the
        last refill, of ``n_markers`` in a full bin.  An empty bin is always refilled."""
        if markers_left == 0:
            return True
        if self.kind == "below":
            return markers_left < self.value * n_markers
        return since_refill >= self.value


@dataclass(frozen=True)
class BinState:
    """What a sequential bin is like when a grasp starts (recorded in its file)."""

    chain: int  # which bin chain of the session (a live run has one, chain 0)
    markers_left: int  # markers in the bin
    since_refill: int  # grasps since the bin was last (re)filled
    refills: int  # refills of this chain so far (the refill cycle the grasp belongs to)

    def to_dict(self) -> dict:
        return {
            "chain": self.chain,
            "markers_left": self.markers_left,
            "since_refill": self.since_refill,
            "refills": self.refills,
        }

    @classmethod
    def from_dict(cls, d: dict) -> BinState:
        return cls(
            int(d["chain"]), int(d["markers_left"]), int(d["since_refill"]), int(d["refills"])
        )


def fill_draw(
    seed: int, pool_size: int, chain: int | None, grasp_id: int | None = None
) -> tuple[int, int]:
    """``(pool index, symmetry)`` of a fill from a pool of ``pool_size`` settled bins: the
    first of chain ``chain`` (None: the live loop's one chain, its stream as it always
    was) or the refill after grasp ``grasp_id``."""
    import numpy as np

    if grasp_id is not None:
        key = [seed, REFILL_TAG, grasp_id]
    else:
        key = [seed, FIRST_FILL_TAG] if chain is None else [seed, FIRST_FILL_TAG, chain]
    rng = np.random.default_rng(key)
    return int(rng.integers(pool_size)), int(rng.integers(8))


class SequentialBin:
    """A simulator's bin carried from grasp to grasp under a :class:`RefillRule`.

    ``sim`` is a :class:`grasplog.recorder.grasp.GraspSimulator`; ``chain`` None is the
    live loop's single chain (its random streams as they always were).
    """

    def __init__(self, sim, rule: RefillRule, seed: int, chain: int | None = None):
        self.sim = sim
        self.rule = rule
        self.seed = seed
        self.chain = chain
        self.n_markers = sim.params.n_markers
        self.since_refill = 0
        self.refills = 0
        self._fill(None)

    def _fill(self, grasp_id: int | None) -> None:
        self.sim.fill_bin(*fill_draw(self.seed, len(self.sim.bin_pool), self.chain, grasp_id))

    @property
    def state(self) -> BinState:
        """The bin as the next grasp finds it."""
        left = int(self.sim.markers_in_bin().sum())
        return BinState(self.chain or 0, left, self.since_refill, self.refills)

    def after_grasp(self, grasp_id: int) -> None:
        """After grasp ``grasp_id``: continue from the markers at rest where the grasp left
        them (the poses its file records), set aside the ones outside, refill if due."""
        sim = self.sim
        sim.set_markers(sim.marker_world_poses())
        self.settle_rules(grasp_id)

    def settle_rules(self, grasp_id: int) -> None:
        """The bin rules alone (the markers already placed): set aside, let the bin come
        to rest (scene versions with a rest criterion), count, refill."""
        sim = self.sim
        self._set_aside_outside()
        if sim.physics.rests:  # version 4: the next grasp starts where the last one left them
            sim.settle_bin()
            self._set_aside_outside()  # one that slid over a wall while settling
        self.since_refill += 1
        left = int(sim.markers_in_bin().sum())
        if self.rule.due(left, self.since_refill, self.n_markers):
            self._fill(grasp_id)
            self.since_refill = 0
            self.refills += 1

    def _set_aside_outside(self) -> None:
        outside = ~self.sim.markers_in_bin()
        if outside.any():
            self.sim.set_aside(outside)

    def resume_from(self, state: BinState, final_marker_poses, grasp_id: int) -> None:
        """Continue after grasp ``grasp_id``, recorded with bin ``state`` at its start and
        ending with ``final_marker_poses`` (from its file): exactly where an uninterrupted
        chain would be."""
        self.since_refill = state.since_refill
        self.refills = state.refills
        self.sim.set_markers(final_marker_poses)
        self.settle_rules(grasp_id)
