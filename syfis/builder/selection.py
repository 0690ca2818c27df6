"""The landmark of every step under ``--landmark-rule default`` (issue 25; docs/build.md "Landmark tiers").

The paper's rule (``--landmark-rule paper``) writes a row only where the target view has a label
(REVERIE: a quarter of the steps). The default rule gives every step a row; its landmark comes from
the first tier that has one, in this order:

1. ``stairs``  — the move climbs or descends more than :data:`STAIRS_RISE_M` (derived from the graphs,
   see :func:`rise_threshold`); the category becomes UP or DOWN, so the verb says which way. Distinctive
   when no other candidate of the viewpoint goes the same way.
2. ``room``    — the move enters a room of another type, or the step is the STOP (the room it ends in),
   and no other candidate's room has that type (distinctive).
3. ``target``  — the target view's most nameable distinctive label (T ∖ O by synonym group).
4. ``beside``  — the most nameable label of the two level-neighbour views of the target direction that
   no other candidate's view shows and T does not hold.
5. ``room_nondistinctive``   — tier 2's room when another candidate's room has the same type.
6. ``target_nondistinctive`` — T's most nameable label (T ∖ O empty; ``fallback``).
7. ``motion_only`` — nothing: the text is the motion phrase alone ("turn left"), the landmark "", the
   reason counted (:data:`REASON_NOT_DETECTED` or :data:`REASON_NO_LABELS`).

Labels are canonical (:mod:`syfis.landmarks.canonical`: typos mended, junk dropped) before any set is
formed, and a negative is never of the positive's synonym group. The work is done once per *select
key*: the edge of a move (it fixes viewpoint, target view, rise and the room entered), or
``num_edges + viewpoint · 36 + view`` at STOP.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from syfis.builder.setarrays import OK, KeyedSets
from syfis.builder.world import GraphIndex
from syfis.world.geometry import NUM_VIEWS, VIEWS_PER_ROW

RULES = ("default", "paper")
TIERS = ("stairs", "room", "target", "beside", "room_nondistinctive", "target_nondistinctive", "room_here",
         "motion_only")
STAIRS, ROOM, TARGET, BESIDE, ROOM_ND, TARGET_ND, ROOM_HERE, MOTION_ONLY = range(len(TIERS))
ORDER = (STAIRS, ROOM, TARGET, ROOM_ND, BESIDE, TARGET_ND, ROOM_HERE)  # then MOTION_ONLY
STAIRS_LABEL = "stairs"
MOTION_ONLY_LABEL = ""  # the landmark column of a motion-only row
REASON_NOT_DETECTED = "target_view_not_detected"
REASON_NO_LABELS = "target_view_has_no_landmarks"
# The rise (m) above which a move is on stairs: the valley of the |Δz| histogram of the 42,936 edges of
# the 90 Matterport3D graphs between the floor mode (84 % under 0.05 m) and the stairs mode (0.5–1 m):
# 214 edges in [0.25, 0.30) against 340 below and 572 above (rise_threshold, tests/test_build_selection.py).
STAIRS_RISE_M = 0.3


def rise_threshold(rises: np.ndarray, lo: float = 0.1, hi: float = 1.0, width: float = 0.05) -> float:
    """The upper edge of the emptiest ``width``-bin of |rise| in [lo, hi): floors below, stairs above."""
    edges = np.arange(lo, hi + width / 2, width)
    hist, _ = np.histogram(np.abs(rises), bins=edges)
    return float(round(edges[int(np.argmin(hist)) + 1], 6))


def check_rule(rule: str) -> None:
    from syfis.errors import SyfisError

    if rule not in RULES:
        raise SyfisError(f"--landmark-rule must be one of {', '.join(RULES)}, got {rule!r}")


@dataclass
class Vocabularies:
    """What the default rule reads besides the landmark table: canonical labels, rooms, nameability."""

    canon: object  # syfis.landmarks.canonical.LabelCanon
    rooms: object | None  # syfis.landmarks.rooms.RoomMap, None where that module is not there
    nameability: Mapping[str, float] | None
    files: dict[str, str] = field(default_factory=dict)  # file -> sha256 (the fingerprint's part)

    @classmethod
    def load(cls) -> Vocabularies:
        from syfis.io.hashing import sha256_file
        from syfis.io.resources import vocab_dir
        from syfis.landmarks.canonical import CANONICAL_FILE, load_canonical

        files = {CANONICAL_FILE: sha256_file(vocab_dir() / CANONICAL_FILE)}
        canon = load_canonical()
        rooms = nameability = None
        try:
            from syfis.landmarks.rooms import load_room_map

            rooms = load_room_map(canon=canon)
            files["room_types.json"] = _sha_if_there(vocab_dir() / "room_types.json")
        except ImportError:
            pass
        try:
            from syfis.landmarks.salience import load_nameability

            nameability = load_nameability()
            files["landmark_nameability.json"] = _sha_if_there(vocab_dir() / "landmark_nameability.json")
        except ImportError:
            pass
        return cls(canon, rooms, nameability, files)

    def salience(self, label: str) -> float:
        prior = self.nameability
        return 0.0 if prior is None else float(prior.get(label, getattr(prior, "default", 0.0)))


def _sha_if_there(path) -> str:
    from syfis.io.hashing import sha256_file

    return sha256_file(path) if path.is_file() else ""


class CanonicalLookup:
    """A landmark lookup whose labels are canonical (dropped ones left out, repeats once, first score);
    an undetected view reads as empty and is remembered in ``missing``."""

    def __init__(self, lookup: Callable[[str, str, int], tuple | None], canon) -> None:
        self.lookup, self.canon = lookup, canon
        self.missing: set[tuple[str, str, int]] = set()
        self.raw = Counter()  # raw label -> views (the census canon.report turns into what changed)
        self._seen: dict[tuple[str, str, int], tuple] = {}

    def __call__(self, scan: str, vp: str, ix: int) -> tuple:
        key = (scan, vp, ix)
        if key in self._seen:
            return self._seen[key]
        found = self.lookup(scan, vp, ix)
        if found is None:
            self.missing.add(key)
            out: tuple = ((), ())
        else:
            labels, scores = [], []
            for raw, score in zip(*found, strict=True):
                self.raw[raw] += 1
                label = self.canon.canonical(raw)
                if label is not None and label not in labels:
                    labels.append(label)
                    scores.append(score)
            out = (tuple(labels), tuple(scores))
        self._seen[key] = out
        return out


def select_keys(steps, num_edges: int) -> np.ndarray:
    """The select key of each step: its edge, or ``num_edges + set_key`` at STOP."""
    return np.where(steps.is_stop, num_edges + steps.set_key, steps.edge)


def beside_views(t: int) -> tuple[int, ...]:
    """The views next to view t: left and right on its row, then above and below it."""
    row, col = divmod(t, VIEWS_PER_ROW)
    out = [row * VIEWS_PER_ROW + (col - 1) % VIEWS_PER_ROW, row * VIEWS_PER_ROW + (col + 1) % VIEWS_PER_ROW]
    out += [r * VIEWS_PER_ROW + col for r in (row - 1, row + 1) if 0 <= r < NUM_VIEWS // VIEWS_PER_ROW]
    return tuple(out)


def ahead_views(t: int) -> tuple[int, ...]:
    """At the viewpoint a move reaches, the views along the move's heading (view t's column): level,
    below, above, then the level views left and right of it."""
    col = t % VIEWS_PER_ROW
    level = VIEWS_PER_ROW + col
    return (level, col, 2 * VIEWS_PER_ROW + col, VIEWS_PER_ROW + (col - 1) % VIEWS_PER_ROW,
            VIEWS_PER_ROW + (col + 1) % VIEWS_PER_ROW)


def extra_views(set_keys: np.ndarray, index: GraphIndex) -> set[tuple[str, str, int]]:
    """The views the default rule looks at besides the paper's: the target's two neighbours and the
    level views of each key's viewpoint and of its candidates (their room types)."""
    views: set[tuple[str, str, int]] = set()
    vps: set[int] = set()
    for key in np.unique(set_keys).tolist():
        g, t = divmod(key, NUM_VIEWS)
        scan, vp = index.scans[index.vp_scan[g]], index.vp_names[g]
        views.update((scan, vp, v) for v in beside_views(t))
        vps.add(g)
    for _hop in range(2):  # the candidates, and theirs: a viewpoint's room may come from its neighbours
        for g in list(vps):
            s = index.cand_start[g]
            vps.update(index.edge_dst[s : s + index.cand_count[g]].tolist())
    for g in vps:  # every view: the room types, and the views ahead of any move into g
        scan, vp = index.scans[index.vp_scan[g]], index.vp_names[g]
        views.update((scan, vp, v) for v in range(NUM_VIEWS))
    return views


@dataclass(frozen=True)
class Selection:
    """The default rule's landmark per select key: a :class:`KeyedSets` over select keys (what the
    assembly reads), the tier of each, the motion-only reason and the category it forces (−1: none)."""

    keyed: KeyedSets
    num_edges: int
    tier: np.ndarray
    motion_reason: np.ndarray  # 0 none, 1 REASON_NOT_DETECTED, 2 REASON_NO_LABELS
    category: np.ndarray  # category id forced on the step (stairs: UP / DOWN), −1 = the motion rule's
    report: dict  # for info.json: rule, threshold, vocabularies, label hygiene


MOTION_REASONS = ("", REASON_NOT_DETECTED, REASON_NO_LABELS)


def room_types(vps, index: GraphIndex, lookup: CanonicalLookup, rooms) -> dict[int, str | None]:
    """The room of each viewpoint (how a sentence names it, "living room"), from its 36 views' labels
    weighted by their scores (:func:`syfis.landmarks.rooms.viewpoint_label_weights`); a viewpoint whose
    own views say nothing takes the room its navigable neighbours agree on (rooms are contiguous; REVERIE
    leaves most views of a viewpoint empty). None: unknown."""
    if rooms is None:
        return {g: None for g in vps}
    from syfis.landmarks.rooms import viewpoint_label_weights

    def own(g: int) -> str | None:
        scan, vp = index.scans[index.vp_scan[g]], index.vp_names[g]
        room = rooms.infer(viewpoint_label_weights({v: lookup(scan, vp, v) for v in range(NUM_VIEWS)}))
        return None if room is None else rooms.name(room)

    known: dict[int, str | None] = {}
    out: dict[int, str | None] = {}
    for g in vps:
        room = known[g] if g in known else known.setdefault(g, own(g))
        if room is None:
            s = int(index.cand_start[g])
            neighbours = index.edge_dst[s : s + int(index.cand_count[g])].tolist()
            near = {known[n] if n in known else known.setdefault(n, own(n)) for n in neighbours}
            near.discard(None)
            room = near.pop() if len(near) == 1 else None
        out[g] = room
    return out


@dataclass
class _Choice:
    tier: int
    label: str
    distinct: bool
    category: int = -1
    reason: int = 0
    rooms: tuple[str, ...] = ()  # the other candidates' room types (easy negatives of a room)


class _Chooser:
    """The tiers of one select key (see the module docstring), on the base sets of its (viewpoint, view)."""

    def __init__(self, base: KeyedSets, index: GraphIndex, lookup: CanonicalLookup, vocab: Vocabularies,
                 rooms: dict[int, str | None], up: int, down: int) -> None:
        self.base, self.index, self.lookup, self.vocab, self.rooms = base, index, lookup, vocab, rooms
        self.up, self.down = up, down
        self.cols = {name: base.columns[name].to_pylist() for name in ("target_labels", "hard", "easy")}
        rise = index.edge_rise
        self.climbs = np.where(rise >= STAIRS_RISE_M, 1, np.where(rise <= -STAIRS_RISE_M, -1, 0))
        src = index.edge_src
        self.n_up = np.bincount(src[self.climbs > 0], minlength=index.num_vps)
        self.n_down = np.bincount(src[self.climbs < 0], minlength=index.num_vps)

    def choose(self, g: int, t: int, e: int, row: int) -> _Choice:
        """The first tier of :data:`ORDER` that has a landmark for this key."""
        for tier in ORDER:
            choice = self._candidate(tier, g, t, e, row)
            if choice is not None:
                return choice
        scan, vp = self.index.scans[self.index.vp_scan[g]], self.index.vp_names[g]
        missing = (scan, vp, t) in self.lookup.missing
        return _Choice(MOTION_ONLY, MOTION_ONLY_LABEL, False, reason=1 if missing else 2)

    def _candidate(self, tier: int, g: int, t: int, e: int, row: int) -> _Choice | None:
        if tier == STAIRS:
            way = int(self.climbs[e]) if e >= 0 else 0
            others = (self.n_up if way > 0 else self.n_down)[g] - 1
            if not way:
                return None
            return _Choice(STAIRS, STAIRS_LABEL, others == 0, self.up if way > 0 else self.down)
        if tier in (ROOM, ROOM_ND, ROOM_HERE):
            return self._room(tier, g, e)
        pos = int(self.base.positive[row])
        if tier == TARGET:
            distinct = pos >= 0 and not self.base.fallback[row]
            return _Choice(TARGET, self.base.labels[pos], True) if distinct else None
        if tier == TARGET_ND:
            return _Choice(TARGET_ND, self.base.labels[pos], False) if pos >= 0 else None
        return self._beside(g, t, e, row)

    def _room(self, tier: int, g: int, e: int) -> _Choice | None:
        """The room the move enters (of another type than here), or the STOP's; ROOM_HERE: the room the
        move reaches even of the same type. Distinctive when no other candidate's room has its type."""
        index = self.index
        room = self.rooms.get(int(index.edge_dst[e])) if e >= 0 else self.rooms.get(g)
        if room is None or (tier != ROOM_HERE and e >= 0 and room == self.rooms.get(g)):
            return None
        cands = range(int(index.cand_start[g]), int(index.cand_start[g] + index.cand_count[g]))
        others = {self.rooms.get(int(index.edge_dst[c])) for c in cands if c != e} - {None}
        distinct = room not in others
        if (tier == ROOM) != distinct and tier != ROOM_HERE:
            return None
        return _Choice(tier, room, distinct, rooms=tuple(sorted(others - {room})))

    def _beside(self, g: int, t: int, e: int, row: int) -> _Choice | None:
        """The most nameable label beside the target view or ahead at the viewpoint reached that no view
        of another candidate (nor T) shows."""
        index, group = self.index, self.vocab.canon.group
        target = self.cols["target_labels"][row]
        seen = {group(x) for x in target + self.cols["hard"][row] + self.cols["easy"][row]}
        scan, vp = index.scans[index.vp_scan[g]], index.vp_names[g]
        beside = [x for v in beside_views(t) for x in self.lookup(scan, vp, v)[0] if group(x) not in seen]
        if e >= 0:  # what is ahead at the viewpoint the move reaches
            there = index.vp_names[int(index.edge_dst[e])]
            ahead = (x for v in ahead_views(t) for x in self.lookup(scan, there, v)[0])
            beside += [x for x in ahead if group(x) not in seen]
        if not beside:
            return None
        best = max(range(len(beside)), key=lambda i: (self.vocab.salience(beside[i]), -i))
        return _Choice(BESIDE, beside[best], True)

    def pools(self, choice: _Choice, row: int) -> tuple[list[str], list[str]]:
        """Hard (T ∩ O) and easy (O ∖ T, then other rooms) negatives, none of the positive's group."""
        if choice.tier == MOTION_ONLY:
            return [], []
        group = self.vocab.canon.group
        own = group(choice.label)
        hard = [x for x in self.cols["hard"][row] if group(x) != own]
        easy = [x for x in self.cols["easy"][row] if group(x) != own]
        easy += [x for x in choice.rooms if x not in easy and group(x) != own]
        return hard, easy


def select(base: KeyedSets, index: GraphIndex, move_edges: np.ndarray, lookup: CanonicalLookup,
           vocab: Vocabularies, up: int, down: int) -> Selection:
    """The :class:`Selection` of every edge in ``move_edges`` and of a STOP at every key of ``base``."""
    import pyarrow as pa

    n_edges = len(index.edge_src)
    edges = np.unique(move_edges[move_edges >= 0])
    keys = np.concatenate([edges, n_edges + base.keys]).astype(np.int64)
    set_keys = np.concatenate([index.edge_src[edges] * NUM_VIEWS + index.edge_view[edges], base.keys])
    rows = base.rows_of(set_keys)
    vps = set(np.unique(base.keys // NUM_VIEWS).tolist())
    for g in list(vps):
        s = int(index.cand_start[g])
        vps.update(index.edge_dst[s : s + int(index.cand_count[g])].tolist())
    rooms = room_types(sorted(vps), index, lookup, vocab.rooms)
    chooser = _Chooser(base, index, lookup, vocab, rooms, up, down)
    ids: dict[str, int] = {}
    n = len(keys)
    tier, positive, reason = (np.zeros(n, dtype=np.int64) for _ in range(3))
    category = np.full(n, -1, dtype=np.int64)
    distinct = np.zeros(n, dtype=bool)
    hard_flat: list[int] = []
    easy_flat: list[int] = []
    hard_size, easy_size = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    for i, (key, row) in enumerate(zip(keys.tolist(), rows.tolist(), strict=True)):
        e = key if key < n_edges else -1
        g, t = divmod(set_keys[i], NUM_VIEWS)
        choice = chooser.choose(int(g), int(t), e, row)
        hard, easy = chooser.pools(choice, row)
        tier[i], distinct[i], reason[i] = choice.tier, choice.distinct, choice.reason
        category[i] = choice.category
        positive[i] = ids.setdefault(choice.label, len(ids))
        hard_flat.extend(ids.setdefault(x, len(ids)) for x in hard)
        easy_flat.extend(ids.setdefault(x, len(ids)) for x in easy)
        hard_size[i], easy_size[i] = len(hard), len(easy)
    columns = {name: base.columns[name].take(pa.array(rows)) for name in base.columns}
    digest = hashlib.sha256(repr((base.digest, sorted(lookup._seen.items()), sorted(rooms.items()),
                                  sorted(vocab.files.items()), STAIRS_RISE_M)).encode()).hexdigest()
    keyed = KeyedSets(
        keys, [OK] * n, positive, ~distinct,
        np.array(hard_flat, dtype=np.int64), np.cumsum(hard_size) - hard_size, hard_size,
        np.array(easy_flat, dtype=np.int64), np.cumsum(easy_size) - easy_size, easy_size,
        list(ids), columns, digest,
    )
    report = {
        "rule": "default",
        "stairs_rise_m": STAIRS_RISE_M,
        "vocabularies": dict(sorted(vocab.files.items())),
        "rooms_inferred": sum(r is not None for r in rooms.values()),
        "viewpoints": len(rooms),
        "label_hygiene": dict(sorted(vocab.canon.report(lookup.raw).counts.items())),
    }
    return Selection(keyed, n_edges, tier, reason, category, report)
