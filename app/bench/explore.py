"""``xperience bench explore`` (issue 13): the exploratory loop on generated worlds nobody tuned it for.

Distribution
------------
World ``k`` of a study with base seed ``s`` has world seed ``s + k`` and is drawn from its own
generator (:func:`world_rng`), so a world never depends on the worlds before it. Every world seed
lies in ``SEED_RANGE`` ([1 313 000, 1 323 000)), disjoint from every shipped world and every seed a
tuned study used (the shipped worlds use seeds below 2000 and one texture seed of 1.76e9; the
recognition, reach and hypotheses benches and the recognition's validation scenes seeds below
4000): ``tests/app/test_bench_explore.py`` checks it. The texture of an object is seeded from the
world seed and the object's index (:func:`app.sim.textures.texture_seed`), so textures are new too.

The scene is the template world's (``worlds/explore.toml`` by default: its table, robot, run and
``[params]``) with its objects replaced:

- **the target** (named ``target``), of kind ``kinds[k % len(kinds)]``; the default study's kinds are the
  first five (8 of each in 40 worlds), ``untextured`` (issue 18) is chosen with ``--kinds``:

  ============ ====================================================================================
  ``box``      textured box, each side 5-20 cm
  ``book``     flat textured box with more text, 13-17 x 19-24 cm, 4-6 cm high
  ``can``      textured cylinder, radius 3-5 cm, height 8-17 cm
  ``bottle``   tall textured cylinder, radius 3-4 cm, height 17-22 cm
  ``plain``    weakly textured: a box or a cylinder (one in two) of the sizes above, 30-80 shapes
               on its texture (a tenth of a textured one's) and no text
  ``untextured`` uniformly coloured (issue 18): a box or a cylinder as ``plain``, no shape and no
               text at all, one colour; seen through region features (:mod:`skills.vision.regions`)
  ============ ====================================================================================

  The untextured kind is not in the default study, so that the default 40 worlds stayed the same
  world by world when it came: ``--kinds untextured`` is its own study (its neighbours drawn from
  the same kinds: untextured too), ``--kinds box,book,can,bottle,plain,untextured --worlds 48``
  mixes it in (8 of each); the completion rate per kind reports it separately either way. It
  joins the default kinds once it completes >= 80 % of >= 8 worlds with neighbours; session 5
  measured 0.75 (6 of 8, ``--kinds untextured --worlds 8``, default seed), so it stays a study.

  Textured objects carry 300-700 random shapes and 4-14 lines of text (books 10-20); mass
  0.15-0.5 kg, friction 0.3-0.5, a random colour. All uniform within their bounds
  (:class:`ExploreDistribution`);
- its centre uniform over the part of the table top that at least one arm's push skill can push
  (``PushSkill.reachable`` of the coached models in the experience store, asked at run time: the
  band follows the skills, it is not written here), its footprint on the table whole; any yaw
  (uniform in [-180, 180) degrees);
- **0-6 neighbours** (uniform count), each of a kind drawn uniformly from the same five, anywhere
  on the table top, every footprint at least 2 cm from every other (drawn again otherwise; the
  world schema refuses overlaps and would refuse it too);
- **a focus point** (``[params.explore] focus_xy_m`` at the target's centre) in the even-numbered
  worlds, none in the odd ones (where the tree takes the largest hypothesis, the paper's rule).

Per world
---------
``completed`` (the run succeeded with the requested verified pushes), ``pushes`` (verified) and
``attempts``, ``learned_object``: the object owning most of the learned model's visible confirmed
features in the simulator's segmentation of the capture after the last verified push
(``learned_share``: that share; ground truth enters only these figures, never the tree),
``learned_target``, ``confirmed_on_object_frac`` (the run summary's: the share of confirmed
features within 1.5 cm of the nearest true object's surface), ``tipped`` (the target's up axis
more than ``TIPPED_DEG`` from the vertical in the simulator's final pose) and ``tipped_objects``,
``status``, ``failure_reason`` (the failing node's message) and ``failure_class``
(:func:`failure_class`), ``sim_s``, ``wall_s`` and ``cpu_s``, ``kind``, ``focus``,
``neighbours``.

Figures: ``completion_rate``, ``failure_reasons`` (count per class), the medians of pushes,
attempts, sim, wall and CPU time and ``confirmed_on_object_frac``, the completion rate per kind,
with and without a focus point and per neighbour count; the per-world rows; a PNG of the outcomes
by kind (``plot``).
"""

from __future__ import annotations

import colorsys
import copy
import math
import tomllib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import py_trees
import tomli_w
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator
from rich.console import Console
from rich.table import Table

from app.bench.campaign import SERIAL, Backend, CampaignResult, Outcome, Task, run_campaign
from app.coaching import ensure_task_skills
from app.run import run_world
from app.sim.evaluation import CaptureGroundTruth
from app.storage import InputError
from app.world import WORLDS_DIR, World, load_world, parse_world
from behaviours.keys import EXPLORE_HISTORY, EXPLORE_MODEL
from behaviours.ports import ArmSide
from behaviours.push import LearnedPush

#: Worlds of the study by default (the issue's "at least 40").
WORLDS = 40
#: Every world seed of the study lies in [start, stop): disjoint from the shipped worlds and every tuned study's seeds.
SEED_RANGE = (1_313_000, 1_323_000)
#: The distribution's base seed by default: world k has world seed SEED + k.
SEED = SEED_RANGE[0]
#: The object kinds a study may draw; world k's target is ``kinds[k % len(kinds)]`` of its distribution.
KINDS = ("box", "book", "can", "bottle", "plain", "untextured")
#: The kinds of the default study: the textured and weakly textured ones (40 worlds, 8 of each, as before issue 18);
#: the untextured kind is a study of its own (``--kinds untextured``), so that adding it changed no world of the default study.
DEFAULT_KINDS = KINDS[:5]
#: Kinds drawn as a box or a cylinder (one in ``plain_cylinder_share``), of the sizes of both.
MIXED_SHAPES = ("plain", "untextured")
#: The target object's name in every generated world.
TARGET = "target"
#: An object whose up axis leans more than this from the vertical lies on another face: tipped over, degrees.
TIPPED_DEG = 45.0
#: Bodies of the scene that are no object (:class:`app.sim.evaluation.CaptureGroundTruth` ``names``).
SCENE_BODIES = ("table", "floor", "robot", "background")
#: A learned feature on a scene body this close to an object's pixel counts for the object, px (sub-pixel edge points).
EDGE_PX = 1
#: The failure classes (first match wins) and the words of the failing node's message that put a failure in each.
FAILURE_CLASSES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("tipped_over", ("tipped",)),
    ("off_table", ("off the table",)),
    ("out_of_reach", ("out of reach", "unreachable", "no reachable")),
    ("lost", ("lost", "gone", "out of view", "out of every view")),
    ("no_motion", ("no hypothesis moved", "no motion", "moved nothing")),
    ("no_hypothesis", ("no hypothesis",)),
    ("push_skill", ("push skill", "not coached")),
)
#: Classes of the runs that did not fail at a node: the time limit, an exception in the run, a message no rule names.
TIMEOUT, ERROR, OTHER = "timeout", "error", "other"
#: The study's targets (issue 13).
TARGETS = {"completion_rate_min": 0.90, "confirmed_on_object_frac_median_min": 0.95, "wall_s_max": 1800.0}
#: Bar colours of the failure classes in the outcome plot (green is the completed worlds').
FAILURE_COLOURS = ("tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan", "tab:blue")
#: Sampling grid of the reach band's description in the JSON, m.
BAND_GRID_M = 0.01

Range = tuple[float, float]
IntRange = tuple[int, int]


class ExploreDistribution(BaseModel):
    """The bounds of every draw of a generated world (uniform within each); see the module docstring."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kinds: tuple[str, ...] = Field(DEFAULT_KINDS, min_length=1, description="Target kinds, cycled over the worlds; neighbours draw from them.")
    box_side_m: Range = Field((0.05, 0.20), description="Each side of a textured or plain box, m.")
    book_width_m: Range = Field((0.13, 0.17), description="The shorter side of a book's cover, m.")
    book_length_m: Range = Field((0.19, 0.24), description="The longer side of a book's cover, m.")
    book_height_m: Range = Field((0.04, 0.06), description="A book's thickness (it lies flat), m.")
    can_radius_m: Range = Field((0.03, 0.05), description="Radius of a can, m.")
    can_height_m: Range = Field((0.08, 0.17), description="Height of a can, m.")
    bottle_radius_m: Range = Field((0.03, 0.04), description="Radius of a bottle, m.")
    bottle_height_m: Range = Field((0.17, 0.22), description="Height of a bottle, m.")
    plain_cylinder_share: float = Field(0.5, ge=0, le=1, description="Share of the plain and untextured objects that are cylinders "
                                        "(else boxes).")
    mass_kg: Range = Field((0.15, 0.5), description="Mass of any object, kg.")
    friction: Range = Field((0.3, 0.5), description="Coulomb friction of any object.")
    textured_shapes: IntRange = Field((300, 700), description="Random shapes on a textured object's texture (inclusive).")
    textured_text_lines: IntRange = Field((4, 14), description="Lines of text on a textured box, can or bottle (inclusive).")
    book_text_lines: IntRange = Field((10, 20), description="Lines of text on a book (inclusive).")
    plain_shapes: IntRange = Field((30, 80), description="Shapes on a weakly textured object's texture (inclusive); no text. "
                                  "Below about 15 a box gives fewer stereo features than a hypothesis needs (measured: 8 in a "
                                  "whole scene with a 10-shape box): that is an untextured object (region features), not a weakly textured one.")
    saturation: Range = Field((0.3, 0.8), description="Saturation of an object's base colour (HSV; hue uniform in [0, 1)).")
    value: Range = Field((0.55, 0.95), description="Value (brightness) of an object's base colour (HSV).")
    neighbours: IntRange = Field((0, 6), description="Objects besides the target (inclusive).")
    gap_m: float = Field(0.02, ge=0, description="Least distance between the footprints of two objects, m.")
    table_margin_m: float = Field(0.01, ge=0, description="Footprints stay this far inside the table top's edge, m.")
    placement_attempts: int = Field(500, ge=1, description="Positions drawn for an object before it is given up (a neighbour) or "
                                                           "the world fails (the target).")

    @model_validator(mode="after")
    def _ordered(self) -> "ExploreDistribution":
        for name in type(self).model_fields:
            value = getattr(self, name)
            if isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value) and value[0] > value[1]:
                raise ValueError(f"{name}: expected (low, high) with low <= high, got {value}")
        unknown = [k for k in self.kinds if k not in KINDS]
        if unknown:
            raise ValueError(f"kinds: unknown kind {unknown[0]!r}, expected some of {', '.join(KINDS)}")
        return self


#: ``reach(side, object_xy)``: whether that arm's push skill can push an object centred there.
Reach = Callable[[ArmSide, NDArray[np.float64]], bool]
#: A footprint as the world schema gives it: ("box", centre, half extents, yaw rad) or ("circle", centre, (radius,), 0).
Footprint = tuple[str, tuple[float, float], tuple[float, ...], float]


# -- geometry of the footprints ------------------------------------------------------------------------

def footprint_of(obj: dict[str, Any]) -> Footprint:
    """The footprint of an ``[[objects]]`` table (as :meth:`app.world.BoxObject.footprint` gives it)."""
    x, y = (float(v) for v in obj["position"])
    if obj["shape"] == "cylinder":
        return "circle", (x, y), (float(obj["radius"]),), 0.0
    return "box", (x, y), (float(obj["size"][0]) / 2, float(obj["size"][1]) / 2), math.radians(float(obj["yaw_deg"]))


def half_extent(footprint: Footprint) -> tuple[float, float]:
    """Half extents (x, y) of the footprint's axis-aligned bounding box, m."""
    kind, _, size, yaw = footprint
    if kind == "circle":
        return size[0], size[0]
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return c * size[0] + s * size[1], s * size[0] + c * size[1]


def _corners(footprint: Footprint) -> NDArray[np.float64]:
    """The four corners (4, 2) of a box footprint, m."""
    _, (x, y), (hx, hy), yaw = footprint
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _point_to_box(point: NDArray[np.float64], box: Footprint) -> float:
    """Distance from ``point`` (2,) to a box footprint (negative inside: minus the depth), m."""
    _, (x, y), (hx, hy), yaw = box
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = c * (point[0] - x) + s * (point[1] - y), -s * (point[0] - x) + c * (point[1] - y)
    du, dv = abs(u) - hx, abs(v) - hy
    outside = math.hypot(max(du, 0.0), max(dv, 0.0))
    return outside if outside > 0 else max(du, dv)


def _segment_distance(p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    ab = b - a
    t = float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def footprint_gap_m(a: Footprint, b: Footprint) -> float:
    """Least distance between two footprints, m; zero or negative when they touch or overlap."""
    if a[0] == "circle" and b[0] == "circle":
        return math.dist(a[1], b[1]) - a[2][0] - b[2][0]
    if a[0] == "circle":
        a, b = b, a
    if b[0] == "circle":
        return _point_to_box(np.asarray(b[1]), a) - b[2][0]
    ca, cb = _corners(a), _corners(b)
    # two boxes overlap when a corner of one lies in the other or, in a cross, when two edges cross
    if any(_point_to_box(p, b) <= 0 for p in ca) or any(_point_to_box(p, a) <= 0 for p in cb) or _edges_cross(ca, cb):
        return 0.0
    # apart: the least distance is from a corner of one to an edge of the other
    return min([_segment_distance(p, cb[i], cb[(i + 1) % 4]) for p in ca for i in range(4)]
               + [_segment_distance(p, ca[i], ca[(i + 1) % 4]) for p in cb for i in range(4)])


def _edges_cross(ca: NDArray[np.float64], cb: NDArray[np.float64]) -> bool:
    """Whether an edge of one box crosses an edge of the other (two boxes in a cross, no corner inside)."""
    def side(p, q, r) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    for i in range(4):
        p, q = ca[i], ca[(i + 1) % 4]
        for j in range(4):
            r, s = cb[j], cb[(j + 1) % 4]
            if side(p, q, r) * side(p, q, s) < 0 and side(r, s, p) * side(r, s, q) < 0:
                return True
    return False


def tilt_deg(pose_3x4: list[float] | NDArray[np.float64]) -> float:
    """Angle between an object's up axis and the vertical, degrees, from its row-major 3 x 4 ``obj2base`` pose (12,)."""
    rotation = np.asarray(pose_3x4, dtype=float).reshape(3, 4)[:, :3]
    return float(np.degrees(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0))))


# -- the generator ---------------------------------------------------------------------------------------

def world_rng(seed: int) -> np.random.Generator:
    """The generator of the world with world seed ``seed``: its draw depends on that seed only."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0xE13]))


def check_seeds(seed: int, worlds: int) -> None:
    """InputError naming ``--seed`` unless every world seed ``seed .. seed + worlds - 1`` lies in ``SEED_RANGE``."""
    start, stop = SEED_RANGE
    if not (start <= seed and seed + worlds <= stop):
        raise InputError(f"--seed: the world seeds {seed}..{seed + worlds - 1} must lie in [{start}, {stop}) "
                         f"(disjoint from every shipped world and every tuned study's seeds)")


def _uniform(rng: np.random.Generator, bounds: Range) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def _integer(rng: np.random.Generator, bounds: IntRange) -> int:
    return int(rng.integers(bounds[0], bounds[1] + 1))


def draw_object(rng: np.random.Generator, kind: str, d: ExploreDistribution) -> dict[str, Any]:
    """An ``[[objects]]`` table of ``kind`` without name, position and yaw (see the module docstring)."""
    shape = kind
    if kind in MIXED_SHAPES:
        shape = "can" if rng.uniform() < d.plain_cylinder_share else "box"
    if shape == "box":
        spec: dict[str, Any] = {"shape": "box", "size": [round(_uniform(rng, d.box_side_m), 4) for _ in range(3)]}
    elif shape == "book":
        spec = {"shape": "box", "size": [round(_uniform(rng, d.book_width_m), 4), round(_uniform(rng, d.book_length_m), 4),
                                         round(_uniform(rng, d.book_height_m), 4)]}
    elif shape == "can":
        # a plain cylinder spans the heights of cans and bottles alike
        height = (d.can_height_m[0], d.bottle_height_m[1]) if kind in MIXED_SHAPES else d.can_height_m
        spec = {"shape": "cylinder", "radius": round(_uniform(rng, d.can_radius_m), 4), "height": round(_uniform(rng, height), 4)}
    else:  # bottle
        spec = {"shape": "cylinder", "radius": round(_uniform(rng, d.bottle_radius_m), 4),
                "height": round(_uniform(rng, d.bottle_height_m), 4)}
    if kind == "plain":
        texture = {"shapes": _integer(rng, d.plain_shapes), "text_lines": 0}
    elif kind == "untextured":
        texture = {"shapes": 0, "text_lines": 0}  # one plain colour all over: region features only
    else:
        lines = d.book_text_lines if kind == "book" else d.textured_text_lines
        texture = {"shapes": _integer(rng, d.textured_shapes), "text_lines": _integer(rng, lines)}
    hue = float(rng.uniform(0.0, 1.0))
    colour = [round(float(c), 4) for c in colorsys.hsv_to_rgb(hue, _uniform(rng, d.saturation), _uniform(rng, d.value))]
    spec.update(mass=round(_uniform(rng, d.mass_kg), 4), friction=round(_uniform(rng, d.friction), 4), color=colour, texture=texture)
    return spec


@dataclass(frozen=True)
class TableTop:
    """The table top's centre (x, y) and size (x, y), m, from the template world."""

    centre: tuple[float, float]
    size: tuple[float, float]

    def draw_inside(self, rng: np.random.Generator, extent: tuple[float, float], margin: float) -> NDArray[np.float64] | None:
        """A centre (2,) uniform over the positions where a footprint of half ``extent`` stays ``margin`` inside; None: none."""
        low = [self.centre[i] - self.size[i] / 2 + extent[i] + margin for i in range(2)]
        high = [self.centre[i] + self.size[i] / 2 - extent[i] - margin for i in range(2)]
        if low[0] > high[0] or low[1] > high[1]:
            return None
        return np.array([rng.uniform(low[0], high[0]), rng.uniform(low[1], high[1])])


def reaching_arms(reach: Reach, xy: NDArray[np.float64]) -> list[str]:
    """The arms whose push skill can push an object centred at ``xy``."""
    return [side.value for side in (ArmSide.LEFT, ArmSide.RIGHT) if reach(side, xy)]


def _place(rng: np.random.Generator, spec: dict[str, Any], name: str, table: TableTop, d: ExploreDistribution,
           placed: list[dict[str, Any]], accept: Callable[[NDArray[np.float64]], bool]) -> dict[str, Any] | None:
    """``spec`` at a random yaw and a random centre on the table that ``accept`` takes, ``gap_m`` from every placed object."""
    for _ in range(d.placement_attempts):
        yaw = round(float(rng.uniform(-180.0, 180.0)), 2)
        candidate = {**spec, "name": name, "position": [0.0, 0.0], "yaw_deg": yaw}
        xy = table.draw_inside(rng, half_extent(footprint_of(candidate)), d.table_margin_m)
        if xy is None:
            continue
        candidate["position"] = [round(float(xy[0]), 4), round(float(xy[1]), 4)]
        if not accept(np.array(candidate["position"])):
            continue
        footprint = footprint_of(candidate)
        if all(footprint_gap_m(footprint, footprint_of(other)) >= d.gap_m for other in placed):
            return candidate
    return None


@dataclass(frozen=True)
class ExploreWorld:
    """One generated world: a campaign task's spec (the validated world in memory) and what it was drawn as."""

    index: int
    seed: int
    kind: str
    shape: str
    focus: bool
    neighbours: int
    pushes: int
    reaching_arms: tuple[str, ...]
    world: World


@dataclass(frozen=True)
class GeneratedWorld:
    """A generated world and its TOML document (for ``--write-worlds``)."""

    spec: ExploreWorld
    document: dict[str, Any]


def generate_world(template: dict[str, Any], index: int, seed: int, reach: Reach, d: ExploreDistribution = ExploreDistribution(),
                   pushes: int | None = None, source: str = "<bench explore>") -> GeneratedWorld:
    """World ``index`` (world seed ``seed``) drawn from the distribution; ``template`` the parsed template world file.

    ``pushes`` overrides the template's ``params.explore.pushes``. ValueError when no position of the
    table top lets either arm push the target (the reach band is empty).
    """
    rng = world_rng(seed)
    table_doc = template.get("table", {})
    table = TableTop(tuple(table_doc.get("position", (0.62, 0.0))), tuple(table_doc.get("size", (0.6, 1.0))))
    kind = d.kinds[index % len(d.kinds)]
    focus = index % 2 == 0
    wanted = _integer(rng, d.neighbours)
    target_spec = draw_object(rng, kind, d)
    target = _place(rng, target_spec, TARGET, table, d, [], lambda xy: bool(reaching_arms(reach, xy)))
    if target is None:
        raise ValueError(f"{source}: no position on the table top within reach of either arm's push skill for world {index}")
    placed = [target]
    for n in range(wanted):
        neighbour = _place(rng, draw_object(rng, str(rng.choice(list(d.kinds))), d), f"neighbour_{n + 1}", table, d, placed,
                           lambda xy: True)
        if neighbour is not None:  # a crowded table: fewer neighbours (the row says how many)
            placed.append(neighbour)
    document = copy.deepcopy(template)
    document["seed"] = int(seed)
    document["description"] = (f"bench explore world {index} (seed {seed}): a {kind} target, {len(placed) - 1} neighbours, "
                                f"{'a' if focus else 'no'} focus point")
    document.setdefault("task", {})["name"] = "explore"
    document["objects"] = placed
    explore = document.setdefault("params", {}).setdefault("explore", {})
    explore.pop("focus_xy_m", None)
    if focus:
        explore["focus_xy_m"] = list(target["position"])
    if pushes is not None:
        explore["pushes"] = int(pushes)
    if "untextured" in d.kinds:  # the region features are off by default (their cost): a study of them turns them on
        document["params"].setdefault("segmentation", {}).setdefault("regions", {})["enabled"] = True
    document.pop("events", None)
    world = parse_world(document, f"{source} world {index}")
    shape = target_spec["shape"]
    spec = ExploreWorld(index, int(seed), kind, shape, focus, len(placed) - 1, world.params.explore.pushes,
                        tuple(reaching_arms(reach, np.array(target["position"]))), world)
    return GeneratedWorld(spec, document)


def generate_worlds(template_path: str | Path, worlds: int, seed: int, reach: Reach, d: ExploreDistribution = ExploreDistribution(),
                    pushes: int | None = None) -> list[GeneratedWorld]:
    """Worlds ``0 .. worlds - 1`` of the study (world seeds ``seed + k``), every one validated by the world schema."""
    check_seeds(seed, worlds)
    template_path = Path(template_path)
    template = tomllib.loads(template_path.read_text(encoding="utf-8"))
    return [generate_world(template, k, seed + k, reach, d, pushes, str(template_path)) for k in range(worlds)]


def write_worlds(generated: list[GeneratedWorld], folder: Path) -> list[Path]:
    """Each world as ``<folder>/explore_<k>.toml`` (``xperience run`` runs one as it ran in the study)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for g in generated:
        path = folder / f"explore_{g.spec.index:02d}.toml"
        header = f"# {g.document['description']}\n# xperience run {path}\n"
        path.write_text(header + tomli_w.dumps(g.document), encoding="utf-8")
        paths.append(path)
    return paths


def store_reach(world: World) -> Reach:
    """The reach of the push skills the template world's runs will use (its experience store's coached models)."""
    skill = LearnedPush.from_store(None, world.params.push, world.params.control)  # reachable() reads the models only
    return skill.reachable


def band_description(reach: Reach, world: World) -> dict[str, Any]:
    """The reach band on a ``BAND_GRID_M`` grid of the table top: per arm the share of the top and the bounding box, m."""
    t = world.table
    xs = np.arange(t.position[0] - t.size[0] / 2, t.position[0] + t.size[0] / 2 + 1e-9, BAND_GRID_M)
    ys = np.arange(t.position[1] - t.size[1] / 2, t.position[1] + t.size[1] / 2 + 1e-9, BAND_GRID_M)
    band: dict[str, Any] = {}
    either = np.zeros((len(xs), len(ys)), dtype=bool)
    for side in (ArmSide.LEFT, ArmSide.RIGHT):
        ok = np.array([[reach(side, np.array([x, y])) for y in ys] for x in xs])
        either |= ok
        i, j = np.nonzero(ok)
        band[side.value] = {"table_share": round(float(ok.mean()), 4),
                            "x_m": [round(float(xs[i].min()), 3), round(float(xs[i].max()), 3)] if len(i) else None,
                            "y_m": [round(float(ys[j].min()), 3), round(float(ys[j].max()), 3)] if len(j) else None}
    band["either_table_share"] = round(float(either.mean()), 4)
    return band


# -- one world: a campaign task --------------------------------------------------------------------------

def segmentation_label(capture: CaptureGroundTruth | None, uv: NDArray[np.float64]) -> tuple[str, float]:
    """The body most of the pixels ``uv`` (n, 2) show in the capture's left segmentation, and its share of them.

    A point whose pixel shows a scene body ('table', 'floor', 'robot' or the background) while an object
    shows within ``EDGE_PX`` of it counts for that object (the nearest such pixel's): an untextured object's
    points are stereo points of its silhouette's edges, whose depth is the object's, and rounding their
    sub-pixel position lands half of them on the table beside it (the counted figure then sat at exactly 0.5).
    """
    if capture is None or len(uv) == 0:
        return "none", 0.0
    seg = capture.segmentation_left
    h, w = seg.shape
    cols = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(uv[:, 1]).astype(int) - 1, 0, h - 1)  # TinyRenderer's row i sits at v = i + 1 (FACTS)
    objects = np.array([body for body, name in capture.names.items() if name not in SCENE_BODIES], dtype=seg.dtype)
    bodies = seg[rows, cols].copy()
    offsets = sorted(((dr, dc) for dr in range(-EDGE_PX, EDGE_PX + 1) for dc in range(-EDGE_PX, EDGE_PX + 1)),
                     key=lambda o: (o[0] ** 2 + o[1] ** 2, o))  # nearest first
    for dr, dc in offsets:
        scene = ~np.isin(bodies, objects)
        if not scene.any():
            break
        near = seg[np.clip(rows + dr, 0, h - 1), np.clip(cols + dc, 0, w - 1)]
        take = scene & np.isin(near, objects)
        bodies[take] = near[take]
    labels = [capture.names.get(int(b), "background") for b in bodies]
    values, counts = np.unique(labels, return_counts=True)
    best = int(np.argmax(counts))
    return str(values[best]), round(float(counts[best] / len(labels)), 3)


def _peek(key: str) -> Any:
    """The blackboard's value of ``key`` (absolute), None if unset: py_trees' introspection read, with no client
    (a client per tick would pile up in the blackboard's client registry)."""
    try:
        return py_trees.blackboard.Blackboard.get(key)
    except KeyError:
        return None


@dataclass
class SegmentationProbe:
    """Per tick (``run_world(on_tick=...)``): after each verified push, the body the learned model's visible confirmed features show.

    Reads the tree's blackboard and the simulator's segmentation; it writes nothing the tree reads.
    """

    labels: list[str] = field(default_factory=list)
    shares: list[float] = field(default_factory=list)
    verified: int = 0

    def __call__(self, sim: Any) -> None:
        # From the first tick on (a verified push's capture comes later): the captures keep their segmentation.
        sim.evaluation.record_captures()
        history = _peek(EXPLORE_HISTORY) or []
        verified = sum(bool(r.moved) for r in history)
        if verified <= self.verified:
            return
        self.verified = verified
        model = _peek(EXPLORE_MODEL)
        members = [f for f in model.confirmed if f.visible] if model is not None else []
        label, share = segmentation_label(sim.evaluation.last_capture(), np.array([f.uv for f in members]).reshape(-1, 2))
        self.labels.append(label)
        self.shares.append(share)


def failure_class(status: str, message: str | None, completed: bool) -> str | None:
    """The run's failure class: None when completed; else the first of ``FAILURE_CLASSES`` whose words the failing
    node's message holds (lower case), ``timeout`` at the time limit, ``error`` when the run raised, ``other`` else."""
    if completed:
        return None
    if status == "TIMEOUT":
        return TIMEOUT
    if status == "ERROR":
        return ERROR
    text = (message or "").lower()
    for name, words in FAILURE_CLASSES:
        if any(w in text for w in words):
            return name
    return OTHER


@dataclass(frozen=True)
class ExploreInputs:
    """What every world shares: the template world file (resolves the robot model, names the runs) and where to record."""

    world_path: Path
    record_dir: Path | None = None


def explore_run(inputs: ExploreInputs, spec: ExploreWorld) -> tuple[dict[str, Any], SegmentationProbe]:
    """Run one generated world as the study does (no file written unless recording): its run summary and its probe.

    The summary is the one ``xperience run`` of the world's written file gives (but for ``world``,
    ``recording`` and ``wall_s``): ``tests/app/test_bench_explore.py`` checks it.
    """
    probe = SegmentationProbe()
    out = inputs.record_dir / f"explore_{spec.index:02d}.rrd" if inputs.record_dir is not None else None
    return run_world(inputs.world_path, out, world=spec.world, record=out is not None, on_tick=probe).summary, probe


def run_explore_world(inputs: ExploreInputs, spec: ExploreWorld) -> dict[str, Any]:
    """Run one generated world (a campaign task, no file written unless recording); its row of figures."""
    return world_row(spec, *explore_run(inputs, spec))


def world_row(spec: ExploreWorld, s: dict[str, Any], probe: SegmentationProbe) -> dict[str, Any]:
    """One world's figures from its run summary and its segmentation probe (see the module docstring)."""
    pushes = int(s.get("pushes") or 0)
    completed = s["status"] == "SUCCESS" and pushes >= spec.pushes
    poses = s.get("final_object_poses") or {}
    tilts = {name: round(tilt_deg(pose), 1) for name, pose in poses.items()}
    learned = probe.labels[-1] if probe.labels else None
    target = next(o for o in spec.world.objects if o.name == TARGET)
    size = list(target.size) if target.shape == "box" else [2 * target.radius, 2 * target.radius, target.height]
    return {
        "index": spec.index, "seed": spec.seed, "kind": spec.kind, "shape": spec.shape, "focus": spec.focus,
        "neighbours": spec.neighbours, "size_m": [round(float(v), 4) for v in size],
        "position_m": [float(v) for v in target.position], "yaw_deg": float(target.yaw_deg), "reaching_arms": list(spec.reaching_arms),
        "requested_pushes": spec.pushes, "completed": completed, "status": s["status"], "pushes": pushes,
        "attempts": int(s.get("push_attempts") or 0), "arms": s.get("arms", []),
        "learned_object": learned, "learned_share": probe.shares[-1] if probe.shares else None,
        "learned_target": learned == TARGET if learned is not None else None, "learned_by_push": list(probe.labels),
        "object_nearest": s.get("object"), "confirmed_on_object_frac": s.get("confirmed_on_object_frac"),
        "target_tilt_deg": tilts.get(TARGET), "tipped": bool(tilts.get(TARGET, 0.0) > TIPPED_DEG),
        "tipped_objects": sorted(n for n, t in tilts.items() if t > TIPPED_DEG),
        "failure_reason": s.get("failure_reason"), "failed_behaviour": s.get("failed_behaviour"),
        "failure_class": failure_class(s["status"], s.get("failure_reason"), completed),
        "recoveries": s.get("recoveries", []), "sim_s": s.get("sim_s"),
    }


# -- the study --------------------------------------------------------------------------------------------

def _line(outcome: Outcome, done: int, total: int) -> str:
    if not outcome.ok():
        return f"{outcome.key} ({done}/{total}): ERROR {outcome.error.splitlines()[0] if outcome.error else ''}"
    r = outcome.value
    verdict = "completed" if r["completed"] else f"{r['failure_class']}: {r['failure_reason']}"
    return (f"{outcome.key} ({done}/{total}): {r['kind']} {'focus' if r['focus'] else 'no focus'} {r['neighbours']} nbrs: {verdict}; "
            f"{r['pushes']}/{r['attempts']} pushes, learned {r['learned_object']}, {r['sim_s']:.0f} s sim, {outcome.wall_s:.0f} s wall")


def run_explore_benchmark(template_path: str | Path = WORLDS_DIR / "explore.toml", worlds: int = WORLDS, seed: int = SEED,
                          backend: Backend = SERIAL, record_dir: Path | None = None, partial: Path | None = None,
                          resume: bool = False, pushes: int | None = None, write_dir: Path | None = None,
                          plot: Path | None = None, distribution: ExploreDistribution = ExploreDistribution(),
                          progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The study of the module docstring on ``backend``: coach what is missing, draw every world, run them, aggregate."""
    log = progress or (lambda message: None)
    if worlds < 1:
        raise InputError(f"--worlds: expected a positive count, got {worlds}")
    if pushes is not None and pushes < 1:
        raise InputError(f"--pushes: expected a positive count, got {pushes}")
    check_seeds(seed, worlds)
    template_path = Path(template_path)
    template = load_world(template_path)
    ensure_task_skills(template, template_path, log)  # before the campaign: every worker reads the one store
    reach = store_reach(template)
    generated = generate_worlds(template_path, worlds, seed, reach, distribution, pushes)
    if write_dir is not None:
        log(f"wrote {len(write_worlds(generated, write_dir))} worlds to {write_dir}")
    tasks = [Task(f"world-{g.spec.index:02d}", g.spec) for g in generated]
    result = run_campaign("bench explore", tasks, run_explore_world, ExploreInputs(template_path, record_dir), backend, partial,
                          resume, progress=None if progress is None else lambda o, d, t: log(_line(o, d, t)))
    figures = explore_figures(result, [g.spec for g in generated])
    figures.update(seed=seed, seed_range=list(SEED_RANGE), template=str(template_path), distribution=distribution.model_dump(mode="json"),
                   band=band_description(reach, template), tipped_deg=TIPPED_DEG,
                   failure_rules={name: list(words) for name, words in FAILURE_CLASSES}, targets=TARGETS)
    figures["plot"] = plot_outcomes(figures, plot) if plot is not None else None
    return figures


def _median(values: list[Any]) -> float | None:
    values = [v for v in values if v is not None]
    return round(float(np.median(values)), 3) if values else None


def _rate(rows: list[dict[str, Any]]) -> float | None:
    return round(float(np.mean([r["completed"] for r in rows])), 4) if rows else None


def explore_figures(result: CampaignResult, specs: list[ExploreWorld]) -> dict[str, Any]:
    """The study's figures from its campaign: every world's row (a run that raised counts as a failure of class ``error``)."""
    by_key = result.by_key()
    rows = []
    for spec in specs:
        outcome = by_key.get(f"world-{spec.index:02d}")
        if outcome is None:
            continue  # interrupted before it ran
        if outcome.ok():
            row = dict(outcome.value)
        else:
            row = {"index": spec.index, "seed": spec.seed, "kind": spec.kind, "shape": spec.shape, "focus": spec.focus,
                   "neighbours": spec.neighbours, "requested_pushes": spec.pushes, "completed": False, "status": "ERROR", "pushes": 0,
                   "attempts": 0, "learned_object": None, "learned_target": None, "confirmed_on_object_frac": None, "tipped": False,
                   "tipped_objects": [], "failure_reason": (outcome.error or "").splitlines()[0], "failure_class": ERROR, "sim_s": None}
        row.update(wall_s=round(outcome.wall_s, 1), cpu_s=round(outcome.cpu_s, 1))
        rows.append(row)
    completed = [r for r in rows if r["completed"]]
    kinds = list(dict.fromkeys(s.kind for s in specs))
    reasons = Counter(r["failure_class"] for r in rows if not r["completed"])
    return {
        "worlds": len(rows),
        "completed": len(completed),
        "completion_rate": _rate(rows),
        "failure_reasons": dict(reasons.most_common()),
        "completion_rate_by_kind": {k: _rate([r for r in rows if r["kind"] == k]) for k in kinds},
        "worlds_by_kind": {k: sum(r["kind"] == k for r in rows) for k in kinds},
        "failure_reasons_by_kind": {k: dict(Counter(r["failure_class"] for r in rows if r["kind"] == k and not r["completed"]))
                                    for k in kinds},
        "completion_rate_with_focus": _rate([r for r in rows if r["focus"]]),
        "completion_rate_without_focus": _rate([r for r in rows if not r["focus"]]),
        "completion_rate_by_neighbours": {str(n): _rate([r for r in rows if r["neighbours"] == n])
                                          for n in sorted({r["neighbours"] for r in rows})},
        "pushes_median": _median([r["pushes"] for r in rows]),
        "attempts_median": _median([r["attempts"] for r in rows]),
        "confirmed_on_object_frac_median": _median([r["confirmed_on_object_frac"] for r in rows]),
        "confirmed_on_object_frac_median_completed": _median([r["confirmed_on_object_frac"] for r in completed]),
        "learned_target_rate_completed": round(float(np.mean([bool(r["learned_target"]) for r in completed])), 4) if completed else None,
        "learned_other_object": sum(1 for r in completed if r["learned_object"] not in (None, TARGET)),
        "learned_other_object_with_focus": sum(1 for r in completed if r["focus"] and r["learned_object"] not in (None, TARGET)),
        "tipped_over": sum(bool(r["tipped"]) for r in rows),
        "sim_s_median": _median([r["sim_s"] for r in rows]),
        "wall_s_per_world_median": _median([r["wall_s"] for r in rows]),
        "cpu_s_per_world_median": _median([r["cpu_s"] for r in rows]),
        "study_wall_s": round(result.wall_s, 1),
        "per_world": rows,
        "failed_tasks": {o.key: o.error for o in result.errors()},
        "campaign": result.summary(),
    }


def plot_outcomes(figures: dict[str, Any], path: Path) -> dict[str, Any]:
    """A PNG of the outcomes by object kind: completed and each failure class, stacked (matplotlib, the ``bench`` extra)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception as error:
        return {"available": False, "error": f"matplotlib not installed ({type(error).__name__}); install the 'bench' extra"}
    rows = figures["per_world"]
    kinds = [k for k in KINDS if k in figures["worlds_by_kind"]]  # the distribution's order (a JSON read back sorts its keys)
    outcomes = ["completed"] + sorted({r["failure_class"] for r in rows if not r["completed"]})
    counts = {o: [sum(1 for r in rows if r["kind"] == k and (r["completed"] if o == "completed" else r["failure_class"] == o))
                  for k in kinds] for o in outcomes}
    fig, ax = plt.subplots(figsize=(8, 4.5))
    bottom = np.zeros(len(kinds))
    for n, o in enumerate(outcomes):
        colour = "tab:green" if o == "completed" else FAILURE_COLOURS[(n - 1) % len(FAILURE_COLOURS)]
        ax.bar(kinds, counts[o], bottom=bottom, label=o, color=colour)
        bottom += np.array(counts[o])
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.set(title=f"bench explore: {figures['completed']}/{figures['worlds']} worlds completed "
                 f"(completion rate {figures['completion_rate']})", xlabel="target kind", ylabel="worlds")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"available": True, "files": [str(path)]}


def print_tables(figures: dict[str, Any], console: Console) -> None:
    """The per-world table, the failure reasons and the rates per kind."""
    worlds = Table("world", "kind", "focus", "nbrs", "status", "pushes", "att.", "learned", "on obj", "tipped", "reason", "sim s",
                   "wall s", title="bench explore: per world")
    for r in figures["per_world"]:
        worlds.add_row(str(r["index"]), r["kind"], "yes" if r["focus"] else "no", str(r["neighbours"]), r["status"],
                       f"{r['pushes']}/{r['requested_pushes']}", str(r["attempts"]), str(r["learned_object"]),
                       "-" if r["confirmed_on_object_frac"] is None else f"{r['confirmed_on_object_frac']:.2f}",
                       "yes" if r["tipped"] else "no", "-" if r["completed"] else f"{r['failure_class']}: {r['failure_reason']}",
                       "-" if r["sim_s"] is None else f"{r['sim_s']:.0f}", f"{r['wall_s']:.0f}")
    console.print(worlds)
    reasons = Table("failure class", "worlds", title="failure reasons")
    for name, count in figures["failure_reasons"].items():
        reasons.add_row(str(name), str(count))
    console.print(reasons)
    kinds = Table("kind", "worlds", "completion rate", "failures", title="by target kind")
    for k, rate in figures["completion_rate_by_kind"].items():
        kinds.add_row(k, str(figures["worlds_by_kind"][k]), str(rate),
                      ", ".join(f"{c} {n}" for c, n in figures["failure_reasons_by_kind"][k].items()) or "-")
    console.print(kinds)
