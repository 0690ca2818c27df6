"""Room types of viewpoints, inferred from the objects visible around them (docs/landmarks.md "Rooms").

A curated map (``vocab/room_types.json``) gives, per room type, the words people use for it and how
strongly each canonical object label says "this is that room" (``toilet`` 3 for bathroom, ``sink`` 1).
The room of a viewpoint is the type with the most evidence, evidence = Σ weight(label) · strength, where
weight is what the caller measures (the box areas of the label summed over the viewpoint's 36 views, by
:func:`viewpoint_label_weights`). No room (None) when the best type has less than ``min_evidence`` or
less than ``min_share`` of all the evidence (a hallway, or a doorway showing two rooms).

The other option, measured against the map (benchmarks/rooms_compare.py, docs/landmarks.md "Rooms"), and
the build's default: :class:`RoomModel`, a naive Bayes model fit on R2R *train* text by
``syfis vocab rooms`` (``vocab/room_model.json``): every train instruction whose last sentence names one
room type ("... and stop in the kitchen") is an example (the labels at the path's last viewpoint, that
room). It predicts the room with the highest posterior over the labels it knows (each label once,
Laplace α = 1) and abstains below ``min_posterior``. Both have ``infer``, ``name`` and ``room_types``.

Pure: labels in, room type out. Reading annotations stays in ``syfis.landmarks.annotations``.
"""

from __future__ import annotations

import json
import math
import re
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError
from syfis.io.resources import read_vocab_json, read_vocab_text
from syfis.landmarks.agreement import fold
from syfis.landmarks.canonical import LabelCanon
from syfis.landmarks.detector import Detection

ROOM_FILE = "room_types.json"
SCHEMA = "syfis.room_types/1"
MODEL_FILE = "room_model.json"
MODEL_SCHEMA = "syfis.room_model/1"
MIN_POSTERIOR = 0.5
TOP_KEYS = {"schema", "about", "min_evidence", "min_share", "rooms"}
ROOM_KEYS = {"names", "evidence"}


@dataclass(frozen=True)
class RoomMap:
    """Room type → (names, label → strength), and the two thresholds of :meth:`infer`."""

    names: Mapping[str, tuple[str, ...]]  # the first name is how a sentence says it ("living room")
    evidence: Mapping[str, Mapping[str, float]]  # label -> {room type: strength}
    min_evidence: float
    min_share: float
    source: str = ""

    @property
    def room_types(self) -> list[str]:
        return list(self.names)

    def scores(self, labels_with_weights: Mapping[str, float]) -> dict[str, float]:
        """Evidence per room type (only the types with some)."""
        out: dict[str, float] = {}
        for label, weight in labels_with_weights.items():
            for room, strength in self.evidence.get(label, {}).items():
                out[room] = out.get(room, 0.0) + weight * strength
        return out

    def infer(self, labels_with_weights: Mapping[str, float]) -> str | None:
        """The room type of one viewpoint from its canonical labels and their weights; None when the
        evidence is too weak (< ``min_evidence``) or split (best < ``min_share`` of the total)."""
        scores = self.scores(labels_with_weights)
        if not scores:
            return None
        room = min(scores, key=lambda r: (-scores[r], r))  # ties: alphabetical, deterministic
        best, total = scores[room], sum(scores.values())
        return room if best >= self.min_evidence and best >= self.min_share * total else None

    def name(self, room: str) -> str:
        """How a sentence names the room type."""
        return self.names[room][0]


def viewpoint_label_weights(views: Mapping[int, Detection], canon: LabelCanon | None = None
                            ) -> dict[str, float]:
    """Label → its scores (box area shares for annotations) summed over the views of one viewpoint,
    labels canonicalised (dropped labels left out) when ``canon`` is given."""
    out: dict[str, float] = {}
    for labels, scores in views.values():
        for raw, score in zip(labels, scores, strict=True):
            label = canon.canonical(raw) if canon is not None else raw
            if label:
                out[label] = out.get(label, 0.0) + float(score)
    return out


def room_types_of_scan(viewpoint_labels: Mapping[str, Mapping[str, float]], room_map: RoomMap
                       ) -> dict[str, str | None]:
    """Viewpoint → room type (or None) for every viewpoint of a scan, in one pass."""
    return {vp: room_map.infer(labels) for vp, labels in viewpoint_labels.items()}


def _line_of(text: str, key: str, nth: int = 1) -> str:
    """``line N`` of the nth occurrence of ``"key":`` in a JSON text (for errors), or "" if not found."""
    hits = [m.start() for m in re.finditer(re.escape(json.dumps(key)) + r"\s*:", text)]
    if len(hits) < nth:
        return ""
    return f"line {text.count(chr(10), 0, hits[nth - 1]) + 1}"


def _pairs_checker(source: str, text: str):
    def hook(pairs: list[tuple[str, object]]) -> dict:
        out: dict = {}
        for key, value in pairs:
            if key in out:
                raise DataError(source, _line_of(text, key, 2), f"key {key!r} is listed twice in one object",
                                "keep one entry per key")
            out[key] = value
        return out
    return hook


def _number(value: object, source: str, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
        raise DataError(source, where, f"{what} must be a number ≥ 0, got {value!r}")
    return float(value)


def parse_room_map(text: str, source: str = "<room map>", canon: LabelCanon | None = None) -> RoomMap:
    """Read and check a room map. With ``canon``: every label must be canonical (not mapped or dropped
    by the table) and a group's name stands for all its members."""
    try:
        data = json.loads(text, object_pairs_hook=_pairs_checker(source, text))
    except json.JSONDecodeError as e:
        raise DataError(source, f"line {e.lineno}", f"not valid JSON: {e.msg}") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise DataError(source, "", f"expected a JSON object with \"schema\": {SCHEMA!r}")
    for key in data:
        if key not in TOP_KEYS:
            raise DataError(source, _line_of(text, key), f"unknown key {key!r}",
                            f"the keys are {', '.join(sorted(TOP_KEYS))}")
    rooms = data.get("rooms")
    if not isinstance(rooms, dict) or not rooms:
        raise DataError(source, _line_of(text, "rooms"), "'rooms' must map room types to their entries")
    names: dict[str, tuple[str, ...]] = {}
    evidence: dict[str, dict[str, float]] = {}
    owner: dict[str, str] = {}
    for room, entry in rooms.items():
        where = _line_of(text, room)
        if not isinstance(entry, dict) or set(entry) - ROOM_KEYS:
            extra = sorted(set(entry) - ROOM_KEYS) if isinstance(entry, dict) else []
            raise DataError(source, where, f"room {room!r}: unknown key {extra[0]!r}" if extra else
                            f"room {room!r} must be an object", "each room has 'names' and 'evidence'")
        words = entry.get("names")
        if not isinstance(words, list) or not words or not all(isinstance(w, str) and w for w in words):
            raise DataError(source, where, f"room {room!r}: 'names' must be a non-empty list of words")
        for word in words:
            if word in owner:
                raise DataError(source, where, f"room name {word!r} is listed twice "
                                f"(rooms {owner[word]!r} and {room!r})", "a word names one room type")
            owner[word] = room
        names[room] = tuple(words)
        for label, strength in (entry.get("evidence") or {}).items():
            at = _line_of(text, label)
            if canon is not None and canon.canonical(label) != label:
                why = canon.drop_reason(label) or f"the table maps it to {canon.canonical(label)!r}"
                raise DataError(source, at, f"room {room!r}: unknown key {label!r} (not a canonical label: "
                                f"{why})", "use the canonical label of vocab/landmark_canonical.tsv")
            evidence.setdefault(label, {})[room] = _number(strength, source, at, f"strength of {label!r}")
    if canon is not None:
        evidence = _spread_to_groups(evidence, canon)
    return RoomMap(names, evidence, _number(data.get("min_evidence", 0.0), source, "", "min_evidence"),
                   _number(data.get("min_share", 0.0), source, "", "min_share"), source)


def _spread_to_groups(evidence: dict[str, dict[str, float]], canon: LabelCanon
                      ) -> dict[str, dict[str, float]]:
    """A group's name stands for its members that the map does not list themselves."""
    out = dict(evidence)
    for member, group in canon.groups.items():
        if member not in out and group in evidence:
            out[member] = evidence[group]
    return out


def load_room_map(path: str | Path | None = None, canon: LabelCanon | None = None) -> RoomMap:
    """The room map at ``path`` (default: the committed ``vocab/room_types.json``)."""
    path, text = read_vocab_text(path, ROOM_FILE, "room map",
                                 f"pass a JSON file in the format of vocab/{ROOM_FILE}")
    return parse_room_map(text, str(path), canon)


def named_rooms(words: Iterable[str], room_map: RoomMap) -> set[str]:
    """The room types a sentence's words name (a name of several words counts as consecutive words;
    plurals folded as in ``agreement.fold``: "bedrooms" names bedroom)."""
    tokens = [fold(w) for w in words]
    found: set[str] = set()
    for room, room_names in room_map.names.items():
        for name in room_names:
            parts = [fold(p) for p in name.split()]
            if any(tokens[i:i + len(parts)] == parts for i in range(len(tokens) - len(parts) + 1)):
                found.add(room)
    return found


# --- the model fit on R2R train text ------------------------------------------------------------------


@dataclass(frozen=True)
class RoomModel:
    """Naive Bayes over the labels of a viewpoint (see the module docstring); built from counts."""

    names: Mapping[str, tuple[str, ...]]
    log_prior: Mapping[str, float]
    log_lik: Mapping[str, Mapping[str, float]]  # label -> room -> log P(label | room)
    log_unseen: Mapping[str, float]  # room -> log P(a known label never seen with the room | room)
    min_posterior: float = MIN_POSTERIOR
    source: str = ""

    @classmethod
    def from_counts(cls, names: Mapping[str, tuple[str, ...]], rooms: Mapping[str, int],
                    labels: Mapping[str, Mapping[str, int]], alpha: float = 1.0,
                    min_posterior: float = MIN_POSTERIOR, source: str = "") -> RoomModel:
        """``rooms``: examples per room; ``labels``: label -> room -> examples showing it."""
        n = sum(rooms.values())
        totals = {room: sum(c.get(room, 0) for c in labels.values()) for room in rooms}
        denom = {room: totals[room] + alpha * len(labels) for room in rooms}
        log_lik = {label: {room: math.log((c.get(room, 0) + alpha) / denom[room]) for room in rooms}
                   for label, c in labels.items()}
        return cls(names, {room: math.log(k / n) for room, k in rooms.items()}, log_lik,
                   {room: math.log(alpha / denom[room]) for room in rooms}, min_posterior, source)

    @property
    def room_types(self) -> list[str]:
        return list(self.names)

    def posterior(self, labels_with_weights: Mapping[str, float]) -> dict[str, float]:
        """P(room | the known labels with a weight > 0); empty when it knows none of them."""
        known = [label for label, w in labels_with_weights.items() if w > 0 and label in self.log_lik]
        if not known:
            return {}
        logp = {room: prior + sum(self.log_lik[label][room] for label in known)
                for room, prior in self.log_prior.items()}
        top = max(logp.values())
        z = sum(math.exp(v - top) for v in logp.values())
        return {room: math.exp(v - top) / z for room, v in logp.items()}

    def infer(self, labels_with_weights: Mapping[str, float]) -> str | None:
        """The most probable room type, or None when its posterior is below ``min_posterior``."""
        post = self.posterior(labels_with_weights)
        if not post:
            return None
        room = min(post, key=lambda r: (-post[r], r))
        return room if post[room] >= self.min_posterior else None

    def name(self, room: str) -> str:
        return self.names[room][0]


def last_sentence_words(text: str) -> list[str]:
    """The words of an instruction's last sentence (where R2R says where to stop)."""
    sentences = [s for s in re.split(r"[.!?;]+", text.lower()) if s.strip()]
    return re.findall(r"[a-z]+", sentences[-1]) if sentences else []


def room_examples(episodes: Iterable, labels_at: Callable[[str, str], Iterable[str]], room_map: RoomMap
                  ) -> Iterator[tuple[frozenset[str], str]]:
    """(labels at the last viewpoint, room) for every instruction whose last sentence names one room."""
    for ep in episodes:
        for text in ep.instructions:
            rooms = named_rooms(last_sentence_words(text), room_map)
            if len(rooms) == 1:
                yield frozenset(labels_at(ep.scan, ep.path[-1])), next(iter(rooms))


def count_examples(examples: Iterable[tuple[Iterable[str], str]]) -> tuple[dict[str, int], dict[str, dict]]:
    """(examples per room, label -> room -> examples showing it), keys sorted (a stable file)."""
    rooms: Counter = Counter()
    labels: dict[str, Counter] = {}
    for shown, room in examples:
        rooms[room] += 1
        for label in set(shown):
            labels.setdefault(label, Counter())[room] += 1
    return (dict(sorted(rooms.items())),
            {label: dict(sorted(c.items())) for label, c in sorted(labels.items())})


def load_room_model(path: str | Path | None = None, room_map: RoomMap | None = None) -> RoomModel:
    """The model at ``path`` (default: the committed ``vocab/room_model.json``); room names from
    ``room_map`` (default: the committed map)."""
    path, data = read_vocab_json(path, MODEL_FILE, "room model",
                                 "rebuild it with `syfis vocab rooms --data-dir DIR`")
    if not isinstance(data, dict) or data.get("schema") != MODEL_SCHEMA:
        raise DataError(path, "", f"not a room model (expected \"schema\": {MODEL_SCHEMA!r})",
                        "rebuild it with `syfis vocab rooms --data-dir DIR`")
    room_map = room_map if room_map is not None else load_room_map()
    rooms, labels = data.get("rooms"), data.get("labels")
    if not isinstance(rooms, dict) or not rooms or not isinstance(labels, dict):
        raise DataError(path, "", "'rooms' and 'labels' must be objects of counts")
    unknown = sorted(set(rooms) - set(room_map.names))
    if unknown:
        raise DataError(path, f"room {unknown[0]!r}", "unknown key: a room type the room map does not name",
                        "rebuild the model with the same vocab/room_types.json")
    for room, k in rooms.items():
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise DataError(path, f"room {room!r}",
                            f"the example count must be a positive integer, got {k!r}")
    return RoomModel.from_counts({r: room_map.names[r] for r in rooms}, rooms, labels,
                                 float(data.get("alpha", 1.0)),
                                 float(data.get("min_posterior", MIN_POSTERIOR)), str(path))
