"""The exploration task's tunables (seed §2.3, second paper §IV-V).

Kept apart from :mod:`behaviours.explore` so that :mod:`behaviours.params` can gather them while
the exploration tree's factory takes the assembled :class:`behaviours.params.TaskParams`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from skills.config import ParamGroup


class ExploreParams(ParamGroup):
    """The exploration task: learn an unknown object by pushing it again and again (seed §2.3, second paper §IV-V)."""

    pushes: int = Field(5, ge=1, description="Successful pushes (the object moved) after which the object is learned.")
    max_misses: int = Field(
        3, ge=1, description="Pushes in a row that move no hypothesis before the task fails (each tries another hypothesis)."
    )
    min_features: int = Field(10, ge=3, description="Features a hypothesis or the learned object needs to go on.")
    regaze_attempts: int = Field(1, ge=0, description="Times a lost object is looked for again before the task fails.")
    capture_frames: int = Field(1, ge=1, description="Stereo frames captured before and after each push.")
    seed: int = Field(0, ge=0, description="Seeds the RANSAC of hypotheses and motion estimation.")
    table_margin_m: float = Field(
        0.03, ge=0, description="An object whose centre comes this close to the table's edge is about to fall off, m."
    )
    focus_xy_m: tuple[float, float] | None = Field(
        None, description="A point on the table (x, y), m, that names the object to push: only hypotheses with a point within "
        "focus_radius_m of it are pushed, the one whose median lies nearest it first. None: the largest hypothesis of the scene "
        "(the paper's rule)."
    )
    focus_radius_m: float = Field(0.08, gt=0, description="How near focus_xy_m one of a hypothesis' points must lie for it to be pushed, m.")
    focus_pool_m: float = Field(
        0.15, gt=0, description="When no hypothesis of the scene lies at the focus point, hypotheses are searched again among "
        "the points within this of it alone (a crowded scene's surfaces may have taken a small object's points), m (ours)."
    )
    focus_link_m: float = Field(
        0.03, gt=0, description="When no hypothesis comes of the points near the focus either, the points linked to the one "
        "nearest the focus by steps of at most this are the object, m (ours)."
    )
    focus_link_max_m: float = Field(
        0.06, gt=0, description="When focus_link_m chains fewer than min_features points there, the step grows up to this, "
        "just far enough to chain min_features (a weakly textured object's points lie 4-6 cm apart), m (ours)."
    )
    focus_near_side: bool = Field(
        True, description="When no hypothesis and no chain of min_features points lies at the focus, the object there is its "
        "points within focus_radius_m of the focus together with the points in front of it (its near side, as seen from the "
        "camera) no higher than those: a large box or book shows few points at its centre and the rest on its near faces "
        "(ours)."
    )
    focus_near_side_min_points: int = Field(
        3, ge=1, description="Points within focus_radius_m of the focus the near-side rule needs: with fewer, what stands in "
        "front hides the focus rather than being the object's near side (ours)."
    )
    focus_near_side_rise_m: float = Field(
        0.01, ge=0, description="How far above the highest point at the focus a point in front of it may lie and still be the "
        "object's near side; a higher one belongs to a taller object in front, m (ours: stereo noise of a top face)."
    )
    focus_uncover: bool = Field(
        True, description="When nothing is found at the focus point and a hypothesis an arm can push stands in front of it "
        "(as seen from the camera), that hypothesis is pushed aside once and the focus looked at again (the seed's robot "
        "pushes to perceive); off, the run fails at once saying the focus is hidden (ours)."
    )
    focus_occluder_min_points: int = Field(
        5, ge=1, description="Points of a hypothesis that must stand in front of the focus point for it to be the one that "
        "hides it (the points of the hypothesis with most in front count; ours)."
    )
    search_loose_chains: bool = Field(
        True, description="When a lost object is searched for, the points that no surface hypothesis took but that chain "
        "(steps of hypotheses.link_m) into min_features or more are candidates too: a box's faces after a large push may "
        "hold too few points each for a plane (ours)."
    )
    same_hypothesis_m: float = Field(
        0.03, gt=0, description="A hypothesis whose centre lies within this of one already tried, or of a feature of the object "
        "being learned, is the same object and is not tried again, m."
    )
    height_percentile: float = Field(
        95.0, gt=0, le=100, description="The object's top is this percentile of its features' heights above the table (a "
        "stray feature above it does not count), percent; the push skill picks its contact height and speed from it (ours)."
    )
    tip_over_tilt_deg: float = Field(
        45.0, gt=0, le=180, description="A verified push that turns the object by more than this about a horizontal axis "
        "(the angle between the object's vertical before and after) tipped it over, deg (ours: a sliding object tilts a few "
        "degrees at most, a fallen one about 90)."
    )
    tip_over_height_ratio: float = Field(
        0.6, gt=0, lt=1, description="A push whose verification failed tipped the object over when a hypothesis that is the "
        "object (by descriptors or colour) lies near its old place with its top lower than this fraction of the height it "
        "had, or with its longest extent turned from vertical to horizontal (dimensionless, ours)."
    )
    tip_over_min_drop_m: float = Field(
        0.03, ge=0, description="A fallen object's top came down by this much at least (a flat object cannot fall), m (ours)."
    )
    tip_over_action: Literal["learn_as_it_lies", "fail"] = Field(
        "learn_as_it_lies", description="What a tip-over does: learning goes on with the object as it lies (a fallen object "
        "is re-seeded from the hypothesis where it lies, its accumulated descriptors kept), or the run ends, \"tipped over\"."
    )
    bring_back_attempts: int = Field(
        2, ge=1, description="Bring-backs tried in a row to return an object pushed out of reach before the task fails."
    )
    follow_bring_back: bool = Field(
        True, description="A bring-back whose motion no feature verifies (it carries the object far and may turn it), its "
        "old place empty, is followed to the hypothesis on its path (from where the object stood to the skill's predicted "
        "end, push_path_radius_m) that stands where nothing stood before (the only one that moved, or the one of its "
        "colour): the model is re-seeded there, as after a push (ours; bench explore: a sweep brought a box from 0.69 to "
        "0.55 m, turned 70 deg, and was tried again where the box no longer stood). Off: the bring-back is tried again."
    )
    search_gaze_frac: tuple[tuple[float, float], ...] = Field(
        ((0.0, 0.0), (0.0, 0.6), (0.0, -0.6), (0.6, 0.0)), min_length=1,
        description="Where the head looks when a lost object is searched for: points (x, y) on the table top as fractions "
        "of its half-sizes from its centre (+x away from the robot, +y to its left), in the order tried (dimensionless)."
    )
    reidentify_min_matches: int = Field(
        6, ge=1, description="SIFT matches between the object's accumulated descriptors and a hypothesis' that make the "
        "hypothesis the object when it is searched for (or has fallen), at the best keypoint angle (ours)."
    )
    reidentify_max_color_distance: float = Field(
        0.5, gt=0, description="Largest chi-squared distance between the object's colour histogram and a hypothesis' for the "
        "hypothesis to be the object (when both are known; 0 equal, 1 disjoint) (ours)."
    )
    reidentify_angles_deg: tuple[float, ...] = Field(
        (-90.0, -60.0, -30.0, 30.0, 60.0, 90.0, 180.0),
        description="In-plane keypoint angles at which a scene is described again to re-identify the object, besides the "
        "upright descriptor, deg: a lost or fallen object may lie turned by any angle (ours)."
    )
    reidentify_moved_max_color_distance: float = Field(
        0.6, gt=0, description="When no view of the search re-identifies the object by descriptors (a large push shows it from a "
        "side never seen, or so obliquely that no descriptor matches), a hypothesis that stands where nothing stood before the "
        "push is the object when its colour histogram lies within this chi-squared distance of the object's (0 equal, 1 "
        "disjoint; dimensionless, ours)."
    )
    reidentify_color_margin: float = Field(
        0.05, ge=0, description="A hypothesis re-identified by colour alone must be nearer the object's colour by this than every "
        "other moved hypothesis elsewhere on the table (chi-squared distance, dimensionless, ours): two alike are no answer."
    )
    static_point_m: float = Field(
        0.02, gt=0, description="A point of a searched view within this of a point seen before the push (not the object's own) "
        "stood there before: a hypothesis most of whose points did is a neighbour that did not move, m (ours)."
    )
    static_frac: float = Field(
        0.5, gt=0, le=1, description="The fraction of a hypothesis' points that stood there before the push for it to be a "
        "neighbour that did not move (dimensionless, ours)."
    )
    end_correction_prior_pushes: float = Field(
        2.0, ge=0, description="A push's predicted end is moved by the mean error (along and across the push) of the ends "
        "measured after the run's earlier verified pushes, times n / (n + this), n the pushes measured: with few pushes the "
        "correction is shrunk towards none (0 trusts one push fully), pushes (ours; skills.motion.push_planning)."
    )
    end_correction_max_m: float = Field(
        0.08, ge=0, description="Largest correction of a push's predicted end by the run's measured ends (0: off), m (ours, "
        "not tuned: a larger error is a push gone wrong -- a tip, a neighbour in the way -- and no rule for the next one)."
    )
    anchored_gaze: bool = Field(
        False, description="The gazes at the object re-find it each frame among the sightings by the points of the target as "
        "the gaze began (the object stands still while the head turns), kept to those points, rather than by the last "
        "frame's target: a small piece of it lost the next frame, or a neighbour 2-3 cm away whose points its chain joined, "
        "no longer takes the target along (ours). Off (the default): frame to frame, as the look task does. Measured on "
        "(opt-in): bench explore default seed world 20 is no longer lost (3 pushes, then out of reach), 10 sampled worlds "
        "complete as before; seed 1318005 worlds 0-9 stay 8/10 (world 2 completes, world 9 is lost after its 4th push)."
    )
    gaze_by_place: bool = Field(
        True, description="Issue 18, with the region features on (an object without texture): the gazes at an object just "
        "re-identified in a fresh capture (after the re-gaze's relocation, after the search) steer, on a frame where the target is not re-found, towards its last place (the object stands still while the "
        "head turns) and count that frame centred when the place is, instead of counting it lost and resetting the "
        "centring (lost_ticks such frames in a row still fail); the first gaze of a push still fails as before, so the re-gaze "
        "and the search look for an object that moved. A uniform object is seen by its region edge points, which "
        "come and go from frame to frame: bench recognition --uniform-only scene uni00-1 found the object by region or "
        "descriptors three times after push 4 and lost it each time within 10 frames (0 stereo points within 5 cm of it on "
        "most frames, a few on others), 'Gaze at object found: target lost (10/10)'. Off: as before; without the region "
        "features it never applies (the textured runs are unchanged).")
    jam_other_arm: bool = Field(
        True, description="A push that moved nothing of an object earlier pushes moved, pushed again (no other hypothesis "
        "taken), is "
        "followed by the other arm's push, which pushes it the other way: what jams it (a neighbour, the blocked side) lies "
        "in the first push's direction (ours; bench explore: a book pushed three times into a neighbour by the arm on its "
        "side). Off: the arm by the object's side again, as before."
    )
    jam_reach_extra_m: float = Field(
        0.02, ge=0, description="For that push the other arm counts as reaching the object when it reaches its centre moved "
        "this much farther towards the target point than centre_tolerance_m does: its query held at its coached range's "
        "edge, the push line must still meet the object (PushParams.contact_offset_m); a push that misses moves nothing "
        "again, m (ours)."
    )
    forward_pushes: bool = Field(
        True, description="A push moves the object forward along its direction: a motion the push's verification estimates "
        "that takes the object's centre more than push_back_m behind where it stood (against the push) or farther than "
        "push_path_radius_m from its path (from where it stood to the predicted end) is passed over for the next best one "
        "(a look-alike neighbour's features agree on it), and a hypothesis followed by colour after a push or bring-back "
        "must not lie behind its start either (ours; bench recognition test scenes 25 and 43: a can's model followed a "
        "neighbour 23 cm behind and beside it, a still cylinder beside the start was taken for the pushed box; both runs "
        "ended out of reach after 0 and 1 verified pushes; with it both reach 5, the same store and scenes). Measured: bench "
        "explore seed 1321000 (20 worlds) 0.85 with and without it, every world's outcome the same; default seed 0.925, "
        "failing worlds 1, 20, 36 as before; make run unchanged. Off: any motion, and any hypothesis near the path, as before."
    )
    push_back_m: float = Field(
        0.03, ge=0, description="How far behind where the object stood, along the push, its moved centre (or a followed "
        "hypothesis' median) may lie and still be the push's doing (forward_pushes), m (ours: a centre guessed from the "
        "camera-facing features is off by a few cm, and a jammed push leaves the object where it stood)."
    )
    push_path_radius_m: float = Field(
        0.15, gt=0, description="A push that took the object out of its features' sight is followed by colour only to a "
        "hypothesis one of whose points lies this close to the push's path (from where the object stood to the skill's "
        "predicted end, on the table plane): a push moves the object along its direction, m (ours: the palm's half-width "
        "4.5 cm, an object's half-size up to 12 cm less its features' offset, and the prediction's error of a few cm)."
    )

    outline_centre: bool = Field(
        False, description="The object's centre, the push skill's query, lies PushParams.surface_to_centre_m behind its "
        "points' median along the line of sight only for the share of its points that are point features, which lie on "
        "its camera-facing surface; the share that are region edge points (issue 18, segmentation.regions: a uniform "
        "object's silhouette, top rim and faces) are taken to outline it, their median near its centre: shift = "
        "surface_to_centre_m (1 - that share), of the hypothesis the model was started or re-seeded from (ours). Without "
        "region features every point is a point feature: no change. Off by default (the whole shift, as before): on the "
        "untextured bench explore (8 worlds each) it completed 6/8 against 6/8 on the default seed (worlds 0 and 2 had "
        "tipped a tall cylinder on the first push, the query 3-5 cm behind its centre; with it world 0 completes, world 3 "
        "tips and is pushed out of reach), 5/8 against 6/8 on seed 1318005 (tip-overs 4 against 1: a uniform box's "
        "front-face points put the median in front of its centre, the hand meets it early) and 5/8 against 6/8 on the "
        "fresh seed 1315500: 16/24 against 18/24."
    )

    outline_footprint: bool = Field(
        False, description="Issue 18: a hypothesis whose points are mostly region edge points (outline_footprint_min_share; "
        "a uniformly coloured object's silhouette, top rim and bottom line) is centred, for the push skill's query, on the "
        "footprint they trace on the table (params.footprint: the circle or minimum-area rectangle they lie closest to, "
        "skills/vision/footprint.py), not PushParams.surface_to_centre_m behind their median, which put the query of a "
        "tall uniform cylinder 3-5 cm behind its centre and tipped it; the learned object's centre likewise from its "
        "features' footprint while its model comes from such a hypothesis. Off: as before (ours; see README issue 18). "
        "Off by default: on the untextured bench explore (8 worlds each, --workers 1) it gained on the validation seeds "
        "(6/8 against 6/8 on 1313000, 7/8 against 6/8 on 1318005: 13/16 against 12/16, tip-overs 3 against 5) and lost "
        "on the test seeds (6/8 against 6/8 on 1315500, 5/8 against 7/8 on the new 1319700: 11/16 against 13/16), 24/32 "
        "against 25/32 in all."
    )
    outline_footprint_min_share: float = Field(
        0.8, ge=0, le=1, description="The share of a hypothesis' points that must be region edge points for "
        "outline_footprint to centre it on their footprint (ours: a uniform object's hypothesis is nearly all edge "
        "points, a textured one's few)."
    )

    @property
    def follow_back_m(self) -> float | None:
        """How far behind its start a hypothesis followed by colour may lie (push_back_m with forward_pushes), m; None:
        anywhere near the push's path."""
        return self.push_back_m if self.forward_pushes else None
