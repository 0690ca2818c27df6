"""Template instructions that describe a sample path as it really goes.

A path is cut into sub-instructions the way FG-R2R annotators cut human ones: one per stretch of moves
that ends in the same place (a room, the corridor, a doorway) or climbs the same flight of stairs,
plus a final "stop" that may stand alone or close the last stretch. Each stretch is worded from the
geometry: the turn at its first move (relative heading of the next viewpoint as the agent sees it,
docs/design.md §2–3), leaving / entering rooms, going up or down the stairs, an object walked past, and the
object the goal is next to. Phrasings are drawn from synonyms so that three instructions of one path
differ and extracting the motion from the words is not a lookup.

In the ablation world (``ViewEvidence`` given) a motion-ambiguous move with a landmark cue
(:mod:`syfis.sample.cues`) starts its own stretch, worded towards the cue ("turn left towards the sofa",
or without the turn word, "walk towards the kitchen"). Each sub-instruction records the landmark it
heads for (``Instruction.named``), which the landmark ceiling (:mod:`syfis.sample.ceiling`) reads.
"""

from __future__ import annotations

import math
import random
import re
from dataclasses import dataclass, field

from syfis.sample.cues import Cue, ViewEvidence, is_ambiguous, move_cues
from syfis.sample.furniture import SceneObject
from syfis.sample.house import House, Viewpoint
from syfis.world.graph import NavGraph, agent_views

TURN_THRESHOLD = math.radians(30.0)  # the paper's θh
STAIR_THRESHOLD = math.radians(20.0)  # stair moves climb 34–37°, level moves stay below ~14°

_LEFT = {
    "slight": ("turn slightly left", "bear left", "veer left", "go slightly left"),
    "turn": ("turn left", "make a left", "go left", "take a left", "head left"),
}
_AROUND = ("turn around", "turn all the way around", "make a u-turn")
_UP = (
    "go up the stairs",
    "walk up the stairs",
    "climb the stairs",
    "head upstairs",
    "take the stairs up",
    "walk up the staircase",
)
_DOWN = (
    "go down the stairs",
    "walk down the stairs",
    "descend the stairs",
    "head downstairs",
    "take the stairs down",
    "walk down the staircase",
)
_HALL = (
    "walk down the hallway",
    "continue along the hallway",
    "go straight down the hall",
    "walk forward along the corridor",
    "walk through the hallway",
)
_EXIT = ("exit the {r}", "walk out of the {r}", "leave the {r}", "go out of the {r}")
_ENTER = ("enter the {r}", "walk into the {r}", "go into the {r}", "step inside the {r}")
_TO_DOOR = ("walk to the door", "head to the doorway", "go towards the door")
_TO_ROOM_DOOR = ("walk to the door of the {r}", "go to the {r} door", "head to the doorway of the {r}")
_TO_STAIRS = ("walk to the stairs", "head towards the staircase", "go to the bottom of the stairs")
_TO_LANDING = ("walk to the top of the stairs", "go to the landing", "head to the top of the staircase")
_PAST = ("walk past the {o}", "go past the {o}", "pass the {o}", "continue past the {o}")
_THROUGH = (
    "walk through the {r}",
    "cross the {r}",
    "walk forward through the {r}",
    "go straight across the {r}",
)
_STOP_NEAR = (
    "stop next to the {o}",
    "wait by the {o}",
    "stop in front of the {o}",
    "stop when you reach the {o}",
    "wait near the {o}",
    "stop beside the {o}",
)
_STOP_ROOM = ("stop in the {r}", "wait in the {r}", "stop once you are in the {r}")
_STOP_TOP = ("stop at the top of the stairs", "wait at the top of the staircase")
_STOP_FOOT = ("stop at the bottom of the stairs", "wait at the foot of the staircase")
_STOP_THERE = ("stop there", "wait there", "stop")
_JOIN = (", ", " and ", ", then ", ". ", " then ")
_TURN_TOWARDS = ("{t} towards the {x}", "{t} and head for the {x}", "{t} and walk towards the {x}")
_TOWARDS = (
    "walk towards the {x}",
    "head for the {x}",
    "go towards the {x}",
    "make your way to the {x}",
    "walk over to the {x}",
    "head towards the {x}",
)
CUE_TURN_DROP = 0.5  # share of cued moves worded without their turn word, as people often write
_ROOM_WORDS = {"staircase": "stairs", "landing": "landing"}
# The few inflected words the templates use, for FG-R2R's lemmatised tokens.
_LEMMAS = {"stairs": "stair", "steps": "step", "are": "be", "is": "be", "chairs": "chair"}


@dataclass(frozen=True)
class Stretch:
    """Moves ``first``..``last`` (move k goes from path[k] to path[k+1]) worded as one sub-instruction."""

    first: int
    last: int
    kind: str  # "up" | "down" | "level"


@dataclass(frozen=True)
class PathFacts:
    house: House
    path: list[Viewpoint]
    rel_headings: list[float]  # relative heading of each move as the agent sees it
    elevations: list[float]
    stretches: list[Stretch]
    cues: dict[int, list[Cue]] = field(default_factory=dict)  # move -> its landmark cues (ablation world)


def move_category(rel_heading: float, elevation: float) -> str:
    if elevation >= STAIR_THRESHOLD:
        return "UP"
    if elevation <= -STAIR_THRESHOLD:
        return "DOWN"
    if rel_heading > TURN_THRESHOLD:
        return "RIGHT"
    if rel_heading < -TURN_THRESHOLD:
        return "LEFT"
    return "FORWARD"


def path_facts(
    house: House, graph: NavGraph, path: list[str], heading: float, evidence: ViewEvidence | None = None
) -> PathFacts:
    """The path's geometry and stretches; with ``evidence``, also the cues of its ambiguous moves."""
    by_id = house.by_id()
    vps = [by_id[v] for v in path]
    views = agent_views(graph, path, heading)
    rels, elevs = [], []
    for k, (a, b) in enumerate(zip(path, path[1:], strict=False)):
        cand = graph.candidate(a, b)
        rels.append(cand.rel_heading(views[k]))
        elevs.append(cand.elevation)
    cues: dict[int, list[Cue]] = {}
    if evidence is not None:
        for k, (a, b) in enumerate(zip(path, path[1:], strict=False)):
            cands = graph.candidates(a)
            cats = [move_category(c.rel_heading(views[k]), c.elevation) for c in cands]
            target = next(i for i, c in enumerate(cands) if c.viewpoint == b)
            if is_ambiguous(cats, target):
                found = move_cues(evidence, a, cands, target, house.region_of(vps[k]).kind)
                if found:
                    cues[k] = found
    keys = []
    for k in range(len(path) - 1):
        if elevs[k] >= STAIR_THRESHOLD:
            keys.append(("up",))
        elif elevs[k] <= -STAIR_THRESHOLD:
            keys.append(("down",))
        else:
            keys.append(("level", vps[k + 1].region, vps[k + 1].kind == "door"))
    stretches = []
    start = 0
    for k in range(1, len(keys) + 1):
        if k == len(keys) or keys[k] != keys[start] or k in cues:
            stretches.append(Stretch(start, k - 1, keys[start][0]))
            start = k
    return PathFacts(house, vps, rels, elevs, stretches, cues)


def readable(name: str) -> str:
    return name.replace("#", " ")


def cue_words(cue: Cue) -> str:
    """How an instruction names a cue: "coffee table", "kitchen", "stairs"."""
    return readable(cue.name) if cue.kind == "object" else _ROOM_WORDS.get(cue.name, cue.name)


def _turn(rel: float, rng: random.Random) -> str | None:
    size = abs(rel)
    if size <= TURN_THRESHOLD:
        return None
    if size > math.radians(135):
        return rng.choice(_AROUND)
    phrase = rng.choice(_LEFT["slight" if size < math.radians(60) else "turn"])
    return phrase if rel < 0 else phrase.replace("left", "right")


def _near_segment(obj: SceneObject, a: Viewpoint, b: Viewpoint) -> float:
    ax, ay, bx, by = a.x, a.y, b.x, b.y
    px, py = obj.center[0], obj.center[1]
    dx, dy = bx - ax, by - ay
    t = 0.0 if dx == dy == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def passed_object(facts: PathFacts, stretch: Stretch, avoid: set[str]) -> SceneObject | None:
    """The object of the stretch's end room that the stretch passes closest (within 1.5 m)."""
    end = facts.path[stretch.last + 1]
    best = None
    for obj in facts.house.objects:
        if obj.region != end.region or obj.name in avoid or obj.name in ("door", "light", "rug"):
            continue
        d = min(
            _near_segment(obj, facts.path[k], facts.path[k + 1])
            for k in range(stretch.first, stretch.last + 1)
        )
        if d <= 1.5 and (best is None or d < best[0]):
            best = (d, obj.oid, obj)
    return None if best is None else best[2]


def goal_object(facts: PathFacts) -> SceneObject | None:
    """The object nearest the goal viewpoint in its room (within 1.6 m of the camera's floor spot);
    a door only when nothing else is that close."""
    goal = facts.path[-1]
    best = None
    for obj in facts.house.objects:
        if obj.region != goal.region or obj.name in ("light", "rug", "chandelier"):
            continue
        x0, y0, x1, y1 = obj.footprint()
        d = math.hypot(max(x0 - goal.x, 0.0, goal.x - x1), max(y0 - goal.y, 0.0, goal.y - y1))
        key = (obj.name == "door", d)
        if d <= 1.6 and (best is None or key < best[0]):
            best = (key, obj.oid, obj)
    return None if best is None else best[2]


def _stretch_text(
    facts: PathFacts, stretch: Stretch, rng: random.Random, used: set[str]
) -> tuple[str, Cue | None]:
    """The stretch's words and the landmark they head for (None when they name none ahead)."""
    house = facts.house
    start, end = facts.path[stretch.first], facts.path[stretch.last + 1]
    start_room, end_room = house.region_of(start), house.region_of(end)
    prev_room = house.region_of(facts.path[stretch.first - 1]) if stretch.first > 0 else start_room
    if stretch.kind in ("up", "down"):
        return rng.choice(_UP if stretch.kind == "up" else _DOWN), None
    turn = _turn(facts.rel_headings[stretch.first], rng)
    r_start, r_end = start_room.kind, end_room.kind
    named: Cue | None = Cue("room", r_end)
    in_room = False  # the action only crosses the room (a cue's "towards ..." says as much)
    if end.kind == "door" and start_room.rid == end_room.rid:
        action = rng.choice(_TO_DOOR)
        named = None
    elif end.kind == "door":
        action = rng.choice(_TO_ROOM_DOOR).format(r=r_end)
        if r_start not in ("hallway", "landing", "staircase"):  # straight across from another room's door
            action = f"{rng.choice(_EXIT).format(r=r_start)} and {action}"
    elif start_room.rid != end_room.rid and r_end == "staircase":
        action = rng.choice(_TO_STAIRS)
    elif start_room.rid != end_room.rid and r_end == "landing":
        action = rng.choice(_TO_LANDING)
    elif (
        start_room.rid != end_room.rid
        and r_start not in ("hallway", "landing", "staircase")
        and r_end == "hallway"
    ):
        action = rng.choice(_EXIT).format(r=r_start)
        named = None  # the room it names is behind
    elif start_room.rid != end_room.rid or (start.kind == "door" and prev_room.rid != end_room.rid):
        action = rng.choice(_ENTER).format(r=r_end if r_end != "landing" else "hallway")
    elif r_end == "hallway":
        action = rng.choice(_HALL)
    else:
        in_room = True
        obj = passed_object(facts, stretch, used)
        if obj is not None and rng.random() < 0.8:
            used.add(obj.name)
            action = rng.choice(_PAST).format(o=readable(obj.name))
            named = Cue("object", obj.name)
        else:
            action = rng.choice(_THROUGH).format(r=r_end)
    options = facts.cues.get(stretch.first)
    if options:
        return _cued_text(options, turn, action, in_room, named, rng)
    if turn is None:
        return action, named
    return (f"{turn} and {action}" if rng.random() < 0.6 else f"{turn}, {action}"), named


def _cued_text(
    options: list[Cue],
    turn: str | None,
    action: str,
    in_room: bool,
    named: Cue | None,
    rng: random.Random,
) -> tuple[str, Cue]:
    """A stretch opening with a cued move: towards the cue (sometimes without the turn word), then the
    action where it changes place. When the action already heads for the cue ("enter the kitchen"),
    the action is the cue."""
    cue = rng.choice(options)
    keep_turn = turn is not None and rng.random() >= CUE_TURN_DROP
    if cue == named:
        return (f"{turn} and {action}" if keep_turn else action), cue
    x = cue_words(cue)
    head = rng.choice(_TURN_TOWARDS).format(t=turn, x=x) if keep_turn else rng.choice(_TOWARDS).format(x=x)
    return (head if in_room else f"{head} and {action}"), cue


def _stop_text(facts: PathFacts, rng: random.Random) -> tuple[str, Cue | None]:
    goal = facts.path[-1]
    kind = facts.house.region_of(goal).kind
    last = facts.stretches[-1]
    if kind in ("landing", "staircase") and last.kind == "level":
        # the last stretch already said "walk to the top/bottom of the stairs"
        return rng.choice(_STOP_THERE), None
    if kind == "landing":
        return rng.choice(_STOP_TOP), Cue("room", kind)
    if kind == "staircase":
        return rng.choice(_STOP_FOOT), Cue("room", kind)
    obj = goal_object(facts)
    if obj is not None:
        return rng.choice(_STOP_NEAR).format(o=readable(obj.name)), Cue("object", obj.name)
    return rng.choice(_STOP_ROOM).format(r=kind), Cue("room", kind)


@dataclass(frozen=True)
class Instruction:
    text: str
    sub_texts: list[str]  # the sub-instructions as they appear in ``text`` (with their connectors)
    chunks: list[tuple[int, int]]  # 1-based inclusive path ranges, FG-R2R's chunk_view
    named: list[Cue | None] = field(default_factory=list)  # per sub-instruction: the landmark it heads for


def make_instruction(facts: PathFacts, rng: random.Random) -> Instruction:
    """One instruction for the path, with its FG-R2R sub-instructions and chunks."""
    used: set[str] = set()
    n = len(facts.path)
    parts: list[tuple[str, tuple[int, int]]] = []
    named: list[Cue | None] = []
    for stretch in facts.stretches:
        text, cue = _stretch_text(facts, stretch, rng, used)
        parts.append((text, (stretch.first + 1, stretch.last + 2)))
        named.append(cue)
    stop, stop_cue = _stop_text(facts, rng)
    if rng.random() < 0.5:
        parts.append((stop, (n, n)))
        named.append(stop_cue)
    else:
        text, chunk = parts[-1]
        parts[-1] = (f"{text} and {stop}", chunk)
    sub_texts, pieces = [], []
    for i, (text, _chunk) in enumerate(parts):
        joiner = "" if i == 0 else rng.choice(_JOIN)
        connector = joiner.strip(" ,.")  # "and" / "then" open the next sub-instruction, as in FG-R2R
        sub = f"{connector} {text}" if connector else text
        pieces.append(joiner + text)
        sub_texts.append(sub)
    sentence = "".join(pieces)
    sentence = re.sub(r"(^|\. )([a-z])", lambda m: m.group(1) + m.group(2).upper(), sentence)
    end = rng.choice((". ", ".", ". "))
    return Instruction(sentence + end, sub_texts, [c for _, c in parts], named)


def lemma_tokens(text: str) -> list[str]:
    """Lowercase word tokens with the templates' few inflections lemmatised (FG-R2R style)."""
    return [_LEMMAS.get(w, w) for w in re.findall(r"[a-z0-9]+(?:-[a-z]+)?", text.lower())]
