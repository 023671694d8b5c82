"""The one home of every tunable number: gains, thresholds, tolerances, iteration counts.

Each group is a frozen pydantic model whose fields carry their unit in the description and whose
defaults are the seed's values where the seed gives one (D4.1.1 and its attached papers); where it
is silent the default is ours and the description says why. A world file overrides any field under
``[params.<group>]``; unknown keys are rejected.

Skills take the group they need as an argument; behaviours receive theirs from the tree factories.
Nothing here imports pybullet, py_trees or rerun.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Params(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ControlParams(_Params):
    """Joint-space computed-torque control (seed Eq. 2.2) of each arm.

    The gains give a critically damped error dynamics ``e'' + kv e' + kp e = 0`` per joint. The
    seed gives no numbers; ``kp = 400 s^-2`` (natural frequency 20 rad/s) tracks a reach within
    about 1e-3 rad at 1 kHz on the iiwa model and is stiff enough for reaching.
    """

    control_hz: float = Field(1000.0, gt=0, description="Control and physics rate in Hz.")
    kp: float = Field(400.0, gt=0, description="Stiffness gain in s^-2 (rad/s^2 per rad).")
    kv: float = Field(40.0, gt=0, description="Damping gain in s^-1 (rad/s^2 per rad/s).")
    torque_limit_nm: float = Field(
        300.0, gt=0, description="Per-joint torque saturation in N m (iiwa URDF effort limit)."
    )
    inertia_period_s: float = Field(
        0.005, gt=0, description="The reaching controller re-evaluates the joint-space inertia H(q) this often and holds it in "
        "between (h(q, qd) every step), s (ours: H changes by about 1 % in 5 ms of a fast reach)."
    )


class HeadParams(_Params):
    """Position-controlled pan/tilt head."""

    max_velocity_rad_s: float = Field(
        3.0, gt=0, description="Velocity limit of each head joint's position servo in rad/s."
    )
    max_force_nm: float = Field(20.0, gt=0, description="Torque limit of the head servos in N m.")


class SegmentationParams(_Params):
    """Figure-ground segmentation of textured objects in one image (no prior object model).

    Objects in the seed carry visual features; the table and floor are plain. A pixel belongs to a
    candidate object when the local standard deviation of the smoothed grey image is high.
    """

    blur_sigma_px: float = Field(1.0, ge=0, description="Gaussian pre-blur against pixel noise, px.")
    window_px: int = Field(7, ge=3, description="Side of the local-variance window, px (odd).")
    texture_std_threshold: float = Field(
        14.0, gt=0, description="Local grey-level standard deviation above which a pixel is textured."
    )
    close_px: int = Field(
        11, ge=1, description="Side of the closing kernel that fills an object between its texture edges, px."
    )
    open_px: int = Field(9, ge=1, description="Side of the opening kernel that removes thin edges (table, arm), px.")
    min_area_frac: float = Field(
        0.0015, gt=0, lt=1, description="Smallest blob kept, as a fraction of the image area."
    )
    max_area_frac: float = Field(
        0.5, gt=0, le=1, description="Largest blob kept, as a fraction of the image area."
    )
    min_fill: float = Field(
        0.35, gt=0, le=1, description="Smallest ratio of blob area to its bounding-box area."
    )

    depth_gap_m: float = Field(
        0.01, gt=0, description="3-D gap between image neighbours that separates two objects in one blob, m."
    )
    slant: float = Field(
        2.0, ge=0, description="Allowance for slanted surfaces: multiples of the neighbours' pixel offset at their depth."
    )
    link_radius_px: float = Field(
        25.0, gt=0, description="Stereo points this close in the image may be linked into one object, px."
    )
    max_link_m: float = Field(
        0.035, gt=0, description="Image neighbours farther apart than this in 3-D are never linked, m."
    )
    min_points: int = Field(4, ge=1, description="Stereo points an object sighting needs.")
    table_margin_m: float = Field(
        0.008, ge=0, description="Points closer than this to the table top are the table, m."
    )
    max_object_height_m: float = Field(0.4, gt=0, description="Points higher above the table top are not objects, m.")
    hand_clearance_m: float = Field(
        0.12, ge=0, description="Points this close to one of the robot's own hands are the hand, m."
    )

    @model_validator(mode="after")
    def _odd_window(self) -> "SegmentationParams":
        if self.window_px % 2 == 0:
            raise ValueError("window_px must be odd")
        if self.min_area_frac >= self.max_area_frac:
            raise ValueError("min_area_frac must be below max_area_frac")
        return self


class StereoMatchParams(_Params):
    """Harris interest points with SIFT descriptors, matched along rectified epipolar lines."""

    max_corners: int = Field(600, ge=1, description="Harris points kept per image.")
    quality_level: float = Field(
        0.005, gt=0, lt=1, description="Harris response kept, relative to the strongest."
    )
    min_distance_px: float = Field(4.0, ge=0, description="Minimum spacing of Harris points, px.")
    block_size_px: int = Field(5, ge=3, description="Harris neighbourhood, px.")
    harris_k: float = Field(0.04, gt=0, lt=0.25, description="Harris detector free parameter k.")
    sift_size_px: float = Field(12.0, gt=0, description="Support diameter of the SIFT descriptor, px.")
    row_tolerance_px: float = Field(
        1.0, ge=0, description="Largest row difference of a match in a rectified pair, px."
    )
    ratio: float = Field(0.8, gt=0, le=1, description="Lowe's ratio test on descriptor distances.")
    min_disparity_px: float = Field(1.0, ge=0, description="Smallest disparity accepted, px.")
    max_disparity_px: float = Field(200.0, gt=0, description="Largest disparity accepted, px.")
    min_depth_m: float = Field(0.2, gt=0, description="Nearest triangulated point kept, m.")
    max_depth_m: float = Field(3.0, gt=0, description="Farthest triangulated point kept, m.")
    support_radius_px: float = Field(
        30.0, gt=0, description="Image radius within which a match looks for supporting neighbours, px."
    )
    support_disparity_px: float = Field(
        2.0, gt=0, description="Largest disparity difference of a supporting neighbour, px."
    )
    support_neighbours: int = Field(
        1, ge=0, description="Supporting neighbours a match needs to be kept (0 keeps all)."
    )
    refine_half_window_px: int = Field(
        4, ge=1, description="Half side of the square patch that refines a disparity by correlation, px (4: 9x9)."
    )
    refine_search_px: int = Field(
        2, ge=1, description="Whole-pixel shifts either side of the descriptor match searched by correlation, px."
    )
    refine_iterations: int = Field(
        0, ge=0,
        description="Gauss-Newton (1-D Lucas-Kanade) steps after the correlation peak fit (0: peak fit only); on "
        "rendered 640x480 scenes 3 steps cut the 90th-percentile depth error at 0.6 m from about 7.7 to 4.2 mm.",
    )
    min_ncc: float = Field(
        -1.0, ge=-1, le=1,
        description="Smallest normalised cross-correlation of a refined match; windows across an occluding edge "
        "correlate poorly (-1 keeps all).",
    )


class GazeParams(_Params):
    """Closed-loop gaze: turn the head until the target's image centroid is on the optical axis."""

    tolerance_deg: float = Field(
        2.0, gt=0, description="Angle between target direction and optical axis that counts as centred."
    )
    gain: float = Field(
        0.7, gt=0, le=1, description="Fraction of the measured angular error corrected per tick."
    )
    max_step_deg: float = Field(8.0, gt=0, description="Largest head command change per tick, degrees.")
    settle_ticks: int = Field(3, ge=1, description="Consecutive centred ticks needed to succeed.")
    lost_ticks: int = Field(10, ge=1, description="Consecutive ticks without the target before failing.")
    timeout_s: float = Field(8.0, gt=0, description="Longest a gaze may take, s of simulated time.")
    track_radius_m: float = Field(
        0.02, gt=0, description="A sighting with a point this close to one of the target's last points is the target, m."
    )


class LookParams(_Params):
    """The ``look`` task: find the object nearest the table centre, gaze at it, locate it."""

    detect_attempts: int = Field(
        15, ge=1, description="Ticks spent trying to see any object before the task fails."
    )
    min_target_points: int = Field(
        8, ge=1, description="Stereo points a sighting needs to be preferred as the target."
    )
    estimate_frames: int = Field(
        5, ge=1, description="Stereo frames averaged for the final 3-D position estimate."
    )


class PlaneRansacParams(_Params):
    """RANSAC for planes among stereo points (second attached paper, §III-A and §VI)."""

    iterations: int = Field(1000, ge=1, description="Random three-point samples N_p scored per plane search.")
    tolerance_m: float = Field(0.002, gt=0, description="Largest point-to-plane distance t_p of an inlier, m.")
    preemptive_points: int = Field(
        0, ge=0,
        description="Score all samples on this many random points first, then only the best preemptive_keep on all "
        "points (preemptive RANSAC, for speed: 160 halves the work but loses some small planes; 0: every sample on every "
        "point, as the paper).",
    )
    preemptive_keep: int = Field(20, ge=1, description="Samples re-scored on all points after the preemptive round.")
    reuse_samples: bool = Field(
        True,
        description="In the hypothesis loop, keep a round's samples whose three points are all still in the pool (a "
        "uniform sample of the new pool, like a fresh one) and update their inlier counts by the removed points; draw "
        "only the others anew. Every round still scores iterations samples on all remaining points (ours, for speed; "
        "False: fresh samples every round, as the paper).",
    )
    refine: bool = Field(
        True,
        description="Refit the best plane to its inliers by least squares and take the inliers again (ours; the "
        "paper keeps the three-point plane, which noisy stereo points tilt).",
    )


class CylinderRansacParams(_Params):
    """Two-stage RANSAC for cylinders through the Gaussian image (paper §III-B and §VI, after Chaperon & Goulette).

    Stage one finds axes as great circles of the points' surface normals; stage two finds, per axis, the
    circle through three projected points (the paper's formula) with the most points on it.
    """

    normal_neighbours: int = Field(
        4, ge=2, description="Nearest neighbours that, with the point itself, fit the plane giving its normal."
    )
    axis_iterations: int = Field(500, ge=1, description="Random normal pairs scored as great circles (axis candidates).")
    axis_tolerance_deg: float = Field(
        20.0, gt=0, lt=90,
        description="Largest angle between a normal and a great circle's plane for the normal to lie on it, degrees "
        "(the paper gives none; normals from 5 stereo points 1 cm apart with 1-2 mm noise scatter by 10-15 degrees).",
    )
    max_axes: int = Field(30, ge=1, description="Most distinct axes whose circles are searched.")
    axis_separation_deg: float = Field(
        5.0, ge=0, lt=90, description="Axes closer than this count as the same axis, degrees (ours)."
    )
    circle_iterations: int = Field(
        10000, ge=1, description="Most random three-point circles tried per axis (fewer with few candidate points)."
    )
    circle_confidence: float = Field(
        0.99, gt=0, le=1,
        description="Stop trying circles once a better one would have been drawn with this probability "
        "(the standard adaptive RANSAC bound; 1 always runs circle_iterations).",
    )
    circle_batch: int = Field(256, ge=1, description="Circles scored at once between two checks of the stopping bound.")
    circle_sample_points: int = Field(
        32, ge=0,
        description="Circles are drawn and scored on at most this many of an axis' candidate points, picked at random; "
        "the winner's inliers are then counted on all of them (ours, for speed: on the hypotheses bench 32 points "
        "give the same Table I figures as 64; 0: all, as the paper).",
    )
    tolerance_m: float = Field(0.004, gt=0, description="Largest point-to-cylinder distance of an inlier, m.")
    min_radius_m: float = Field(0.01, gt=0, description="Smallest radius accepted, m (ours: below it the circle fits noise).")
    max_radius_m: float = Field(
        0.06, gt=0, description="Largest radius accepted, m: only small cylinders (cups, cans, bottles), so that several objects do not fuse."
    )
    camera_facing: bool = Field(
        True, description="Count only points on the half of the cylinder that faces the camera."
    )
    reuse: bool = Field(
        True,
        description="In the hypothesis loop, take a cylinder found in an earlier round without a new search when, "
        "re-counted on the remaining points, it still has more inliers than the round's plane (ours: a cylinder "
        "search costs about ten plane searches).",
    )

    @model_validator(mode="after")
    def _radii(self) -> "CylinderRansacParams":
        if self.min_radius_m >= self.max_radius_m:
            raise ValueError("min_radius_m must be below max_radius_m")
        return self


class XMeansParams(_Params):
    """X-means (Pelleg & Moore 2000): k-means that splits a cluster while the split raises the BIC."""

    max_clusters: int = Field(8, ge=1, description="Most clusters one plane is split into (ours).")
    kmeans_iterations: int = Field(20, ge=1, description="Lloyd iterations of each k-means run.")
    covariance: Literal["spherical", "full"] = Field(
        "spherical",
        description="Cluster model of the BIC: 'spherical' (Pelleg & Moore: one shared variance, the paper's) or "
        "'full' (each cluster its own covariance: a uniformly textured rectangle is no longer split in two).",
    )
    min_std_m: float = Field(
        0.001, gt=0, description="Floor of every standard deviation in the BIC, m (the stereo noise), so few points never fit perfectly."
    )
    min_cluster_points: int = Field(
        3, ge=1,
        description="A split is kept only if both halves have this many points; halves below the hypothesis' "
        "min_points are then dropped as outliers (ours: lets a few stray points of a neighbour split off).",
    )
    outlier_factor: float = Field(
        2.5, gt=0,
        description="Points farther from their cluster centre than this many times the cluster's RMS radius "
        "are dropped as outliers (ours: a uniform rectangle's corners lie within 1.8 RMS radii).",
    )


class HypothesisParams(_Params):
    """The hypothesis loop: find the largest plane or cylinder, remove its points, repeat (paper §III, §VI)."""

    min_points: int = Field(10, ge=3, description="Fewest points of a hypothesis; the loop ends when no surface has as many.")
    max_hypotheses: int = Field(0, ge=0, description="Most hypotheses per scene (0: unlimited, as the paper).")
    cylinders: bool = Field(True, description="Look for cylinders as well as planes.")
    split_planes: bool = Field(True, description="Split each plane's points into objects with X-means.")
    link_m: float = Field(
        0.03, ge=0,
        description="A hypothesis' points are split where no chain of points closer than this joins them, and pieces "
        "under min_points are dropped: the paper discards points that lie far from the others (ours: 0 disables).",
    )
    merge_faces: bool = Field(
        True,
        description="After the loop, join hypotheses that are faces of one convex object (a box's faces, a cylinder's "
        "mantle and top): adjacent, and neither in front of the other's surface (ours; the paper keeps every surface "
        "patch a hypothesis of its own).",
    )
    merge_gap_m: float = Field(
        0.02, gt=0,
        description="Two hypotheses are adjacent when a point of one lies within this of a point of the other, m "
        "(ours: Harris points on a textured face lie about 1 cm apart).",
    )
    merge_tolerance_m: float = Field(
        0.008, ge=0,
        description="A point is in front of a hypothesis' surface when it lies more than this outside it - on the "
        "camera's side of its plane, or beyond its cylinder's radius - m (ours: twice the cylinder tolerance, since "
        "planes and radii fitted to small noisy patches are off by a few mm).",
    )
    merge_outside_fraction: float = Field(
        0.1, ge=0, lt=1,
        description="Two hypotheses are faces of one convex object only if at most this fraction of either's points "
        "is in front of the other's surface (ours: stray stereo points).",
    )


class DMPParams(_Params):
    """Discrete dynamic movement primitives (Forte et al. Eqs. 1-4, notation in :mod:`skills.motion`).

    ``alpha_z = 48``, ``beta_z = alpha_z / 4 = 12`` make the transformation system critically damped;
    ``alpha_x = 2`` leaves the phase at ``exp(-2) = 0.14`` at ``t = tau``, so the kernel centres
    ``c_k = exp(-alpha_x (k-1)/(N-1))`` span the demonstration; 27 kernels are the paper's choice
    for the robot reaches (its Fig. 8).
    """

    alpha_z: float = Field(48.0, gt=0, description="Spring-damper gain alpha_z of Eq. (1), dimensionless.")
    beta_z: float = Field(12.0, gt=0, description="Spring gain beta_z of Eq. (1), dimensionless (alpha_z/4: critical damping).")
    alpha_x: float = Field(2.0, gt=0, description="Phase decay alpha_x of Eq. (3), dimensionless.")
    n_kernels: int = Field(27, ge=2, description="Radial basis functions N per degree of freedom.")
    width_scale: float = Field(
        0.3, gt=0, description="Kernel widths h_k = width_scale / (c_{k+1} - c_k)^2; 0.3 (wider than 1, where neighbours "
        "cross at exp(-1/4)) halves to quarters the fit error of a 27-kernel minimum-jerk reach (bench mpg)."
    )
    alpha_g: float = Field(
        24.0, gt=0, description="Goal and weight filter of the on-line runner, tau g' = alpha_g (g_new - g), dimensionless."
    )


class GPParams(_Params):
    """Gaussian process regression from task queries to DMP parameters (MPG, Eqs. 11-16).

    One ARD squared-exponential kernel shared by all outputs (every output standardised), its
    hyperparameters found by maximising the summed log marginal likelihood with restarts.
    """

    n_restarts: int = Field(4, ge=0, description="Random restarts of the hyperparameter search beyond the first.")
    seed: int = Field(0, ge=0, description="Seeds the restarts' starting points.")
    length_scale_bounds: tuple[float, float] = Field(
        (0.05, 50.0), description="Bounds on each length scale, as multiples of the queries' spread along it."
    )
    signal_variance_bounds: tuple[float, float] = Field(
        (1e-2, 1e3), description="Bounds on sigma_f^2 of the standardised outputs."
    )
    noise_variance_bounds: tuple[float, float] = Field(
        (1e-12, 1e-1), description="Bounds on sigma_n^2 of the standardised outputs."
    )
    jitter: float = Field(1e-12, ge=0, description="Added to the kernel diagonal for the Cholesky factor (standardised units).")
    far_std_ratio: float = Field(
        0.5, gt=0, le=1, description="A query whose predictive std exceeds this fraction of sigma_f is flagged as far from the data."
    )
    max_iterations: int = Field(200, ge=1, description="L-BFGS-B iterations per start.")
    min_output_std: float = Field(
        1e-9, ge=0, description="Floor on the spread an output is divided by when standardised (its units): a joint "
        "that does not move the hand (the iiwa's last, for a position query) is constant up to rounding, and scaling "
        "that rounding to unit variance would make the GP explain it as noise."
    )


class LWRParams(_Params):
    """RTG, the baseline of Ude et al. (2010): locally weighted regression over raw trajectories."""

    radius: float = Field(
        0.06, gt=0, description="Influence radius of the tricube weights, in query units (m for reach targets)."
    )
    n_phase_samples: int = Field(
        2000, ge=10, description="Samples of each time-normalised trajectory kept in memory (the paper's 4 s at 500 Hz)."
    )


class IKParams(_Params):
    """Damped-least-squares inverse kinematics of a hand position (3 of the arm's 7 DOF)."""

    damping: float = Field(1e-3, ge=0, description="Damping lambda of (J J^T + lambda^2 I), m.")
    tolerance_m: float = Field(1e-11, gt=0, description="Position error at which the iteration stops, m.")
    max_iterations: int = Field(50, ge=1, description="Iterations per target point.")
    posture_gain_per_m: float = Field(
        2.0, ge=0, description="Null-space pull towards the rest posture per metre of hand travel along a path, 1/m "
        "(per distance, not per sample, so the solution does not depend on the sampling)."
    )


class GuidingParams(_Params):
    """Kinesthetic guiding, seed Eq. (2.1): ``tau = h + J^T f`` (plus viscous joint damping)."""

    joint_damping_nms: float = Field(
        1.5, ge=0, description="Viscous damping -D qd added to the law so the arm's null space does not coast, N m s/rad."
    )


class CoachParams(_Params):
    """The simulated coach: a PD pull of the hand along a minimum-jerk path to each target."""

    stiffness_n_m: float = Field(800.0, gt=0, description="Coach's pull per metre of hand error, N/m.")
    damping_ns_m: float = Field(80.0, ge=0, description="Coach's damping of hand velocity error, N s/m.")
    rot_stiffness_nm_rad: float = Field(3.0, ge=0, description="Coach's torque holding the hand's start orientation, N m/rad.")
    rot_damping_nms_rad: float = Field(
        0.3, ge=0, description="Coach's damping of hand angular velocity, N m s/rad (3 is unstable at 1 kHz: the wrist's inertia is small)."
    )
    reach_s: float = Field(3.0, gt=0, description="Duration of each guided minimum-jerk reach, s.")
    hold_s: float = Field(0.5, ge=0, description="Time the coach holds the hand at the target before letting go, s.")
    return_s: float = Field(1.5, gt=0, description="Time the robot takes to return to the start posture between demonstrations, s.")
    record_hz: float = Field(500.0, gt=0, description="Joint trajectory recording rate (the paper's 500 Hz), Hz.")
    target_offset_m: tuple[float, float, float] = Field(
        (0.06, 0.08, -0.06), description="Centre of the target cuboid relative to the start hand position (base frame), m "
        "(in front of and below the home hand, clear of the default world's objects)."
    )
    target_extent_m: tuple[float, float, float] = Field(
        (0.10, 0.10, 0.10), description="Extent of the target cuboid along x, y, z, m."
    )
    target_spacing_m: float = Field(0.05, gt=0, description="Spacing of the target grid in the cuboid, m.")
    marker_radius_m: float = Field(0.012, gt=0, description="Radius of the coloured hand marker the cameras triangulate, m.")
    marker_min_pixels: int = Field(6, ge=1, description="Marker pixels each image needs for a measurement.")
    measure_frames: int = Field(3, ge=1, description="Stereo frames averaged for a demonstration's measured end point.")


class RigidMotionParams(_Params):
    """Verifying a push: RANSAC over Horn's absolute orientation from three feature pairs (second paper, §IV).

    The paper gives no numbers; the tolerance is a few times the stereo error at arm's length and
    the threshold a motion no stereo noise produces.
    """

    iterations: int = Field(300, ge=1, description="RANSAC samples of three pairs.")
    inlier_tolerance_m: float = Field(0.01, gt=0, description="Largest distance of a moved feature from its prediction, m.")
    min_inliers: int = Field(4, ge=3, description="Pairs that must agree on a motion.")
    translation_weight: float = Field(1.0, ge=0, description="Weight of |t| in the motion measure (dimensionless).")
    rotation_weight_m_per_rad: float = Field(
        0.05, ge=0, description="Weight of the rotation angle in the motion measure, m per rad."
    )
    motion_threshold_m: float = Field(
        0.012, gt=0, description="The hypothesis moved when w_t |t| + w_r phi exceeds this, m."
    )


class AccumulationParams(_Params):
    """Accumulating an object's features over pushes (second paper, §V-A)."""

    inside_radius_frac: float = Field(
        0.8, gt=0, description="A new point lies inside the object within this fraction of the object's extent from its centre."
    )
    exclude_after_fails: int = Field(
        2, ge=1, description="Confirmed features that failed to follow the motion this often stop estimating it."
    )
    discard_after_fails_in_row: int = Field(
        4, ge=1, description="Confirmed features that failed this many times in a row are discarded."
    )
    new_descriptor_distance: float = Field(
        250.0, gt=0, description="A descriptor farther than this (SIFT L2) from all a feature has is added to it."
    )
    match_ratio: float = Field(0.8, gt=0, le=1, description="Lowe's ratio for matching features across a push.")
    match_max_distance: float = Field(350.0, gt=0, description="Largest SIFT L2 distance of a match across a push.")
    rotation_search_deg: tuple[float, ...] = Field(
        (-40.0, -30.0, -20.0, -10.0, 10.0, 20.0, 30.0, 40.0),
        description="In-plane keypoint angles at which the features after a push are described again, besides the upright "
        "descriptor, deg: the stereo SIFT descriptors are upright, and a push that turns the object by 20 degrees or more "
        "(most do) leaves almost none of them matchable; the angle whose matches agree on the most inliers wins (ours).",
    )
    loose_min_inliers: int = Field(
        8, ge=3, description="When no ratio-tested match set shows the object moving, nearest-descriptor pairs (no ratio test) "
        "must agree on a motion this many times: twice the strict minimum, as a third or more of such pairs are wrong (ours).",
    )


class PushParams(_Params):
    """The learned push skill of each arm (seed §2.3): coached pre-push posture and push, generalised by MPG.

    Pushes go towards a central target point in front of the robot and are long enough that the
    object passes it, so that its position oscillates around the point rather than converging to it.
    Positions are in the base frame; the coaching grid lies on the arm's own side of the target.
    """

    target_point_m: tuple[float, float] = Field(
        (0.56, 0.0), description="Central target point (x, y) on the table the pushes aim at, m (directly in front of the robot)."
    )
    at_target_m: float = Field(
        0.02, ge=0, description="An object this close to the target point sideways is at it: the arm alternates, m."
    )
    grid_x_m: tuple[float, ...] = Field((0.5, 0.58, 0.66), min_length=1, description="Coached object positions along x, m.")
    grid_lateral_m: tuple[float, ...] = Field(
        (0.0, 0.08, 0.16), min_length=1, description="Coached object distances sideways from the target, on the arm's side, m."
    )
    hand_height_m: float = Field(0.075, gt=0, description="Height of the palm's outer face above the table top while pushing, m.")
    approach_m: float = Field(0.13, gt=0, description="The push starts this far behind the object's centre, m.")
    lift_m: float = Field(0.1, ge=0, description="The hand comes in this much higher than the push, then descends, m.")
    beyond_target_m: float = Field(
        -0.075, description="The hand stops this far past the target point along the push (but not short of the object's "
        "centre); the object, about 11 cm ahead of the palm's centre at the end, ends some 4 cm beyond the target point, m."
    )
    approach_s: float = Field(1.5, gt=0, description="Time from the start posture to above the pre-push point, s.")
    descend_s: float = Field(0.8, gt=0, description="Time to descend to the pre-push posture, s.")
    push_s: float = Field(2.0, gt=0, description="Time of the push itself, s.")
    hold_s: float = Field(0.3, ge=0, description="The coach holds the hand at the end of the push, s.")
    return_s: float = Field(1.5, gt=0, description="Time the arm takes back to its start posture after a push, s.")
    reach_margin_m: float = Field(
        0.04, ge=0, description="Objects farther than this outside the coached grid are out of reach of the skill, m."
    )
    surface_to_centre_m: float = Field(
        0.03, ge=0, description="The object's stereo features lie on its camera-facing surface: its centre, the skill's query, "
        "is taken this far behind them along the horizontal line of sight, m (ours)."
    )
    align_palm: bool = Field(
        True, description="During the approach the coach turns the palm about the vertical so that its pushing edge is square "
        "to the push (at home it is 26 degrees off, and an oblique edge shoves the object away from the robot at every push)."
    )
    rot_stiffness_nm_rad: float = Field(
        30.0, ge=0, description="Coach's torque per radian of palm orientation error during a push demonstration, N m/rad."
    )
    skill_store: str = Field(
        "recordings/experience", description="Experience store the coached push skills (push_left, push_right) are read from."
    )
    settle_s: float = Field(
        0.2, ge=0, description="A push counts as done this long after its reference (push and return) ends: the arm settles, s."
    )


class ExploreParams(_Params):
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
        None, description="A point on the table (x, y), m, that names the object to push: only hypotheses whose centre lies "
        "within focus_radius_m of it are pushed (largest first). None: the largest hypothesis of the scene (the paper's rule)."
    )
    focus_radius_m: float = Field(0.08, gt=0, description="How near focus_xy_m a hypothesis' centre must lie to be pushed, m.")
    same_hypothesis_m: float = Field(
        0.03, gt=0, description="A hypothesis whose centre lies within this of one already tried, or of a feature of the object "
        "being learned, is the same object and is not tried again, m."
    )


class AdmittanceParams(_Params):
    """Planar admittance of the carrying robot: ``M v' + D (v - v_ff) = w`` per axis (x, y, yaw), robot frame.

    ``w`` is the interaction wrench from both wrists; ``v_ff`` the predicted partner motion when the robot
    leads (0 when it follows). The seed gives no numbers; ours make a follower need about 40 N to walk
    at 0.8 m/s, a common feel for admittance-controlled carrying.
    """

    mass_kg: float = Field(15.0, gt=0, description="Virtual mass of the planar translation, kg.")
    damping_ns_m: float = Field(50.0, gt=0, description="Virtual damping of the planar translation, N s/m.")
    inertia_kgm2: float = Field(6.0, gt=0, description="Virtual inertia about the vertical axis, kg m^2.")
    yaw_damping_nms: float = Field(25.0, gt=0, description="Virtual damping about the vertical axis, N m s/rad.")
    max_speed_m_s: float = Field(1.2, gt=0, description="Largest commanded planar speed, m/s.")
    max_accel_m_s2: float = Field(2.0, gt=0, description="Largest commanded planar acceleration, m/s^2.")
    max_yaw_rate_rad_s: float = Field(1.0, gt=0, description="Largest commanded yaw rate, rad/s.")
    deadband_n: float = Field(2.0, ge=0, description="Planar forces below this are ignored (sensor noise and bias), N.")
    deadband_nm: float = Field(1.0, ge=0, description="Yaw moments below this are ignored, N m.")
    filter_hz: float = Field(10.0, gt=0, description="Cut-off of the first-order low-pass on the measured wrench, Hz.")
    arm_stiffness_n_m: float = Field(
        3000.0, gt=0, description="The arms yield to the planar interaction force with this stiffness (series compliance), N/m."
    )
    max_arm_offset_m: float = Field(0.04, ge=0, description="Largest planar hand offset from the carrying posture, m.")
    arm_offset_damping_m2: float = Field(
        1e-4, gt=0, description="Damping lambda^2 of the pseudo-inverse J^T (J J^T + lambda^2 I)^-1 that maps a planar hand offset "
        "to arm joint offsets, m^2 (a 1 cm lambda: bounded near singular postures)."
    )


class PredictionParams(_Params):
    """Online model of the partner's motion: a quadratic least-squares fit of its recent path, extrapolated."""

    window_s: float = Field(0.8, gt=0, description="History the fit uses, s.")
    horizon_s: float = Field(0.25, ge=0, description="How far ahead the robot moves: the predicted velocity is taken at now + horizon, s.")
    min_samples: int = Field(10, ge=3, description="Samples the fit needs before it predicts.")
    min_speed_m_s: float = Field(0.15, ge=0, description="Below this predicted speed the partner is taken to stand: no lead, m/s.")
    max_residual_m: float = Field(0.01, gt=0, description="RMS fit residual above which the prediction is not trusted, m.")
    max_accel_m_s2: float = Field(1.5, gt=0, description="Fitted accelerations are clipped to this, m/s^2.")
    tangential_gain: float = Field(
        0.0, ge=0, le=1, description="Share of the fitted speed change extrapolated over the horizon (0: constant speed)."
    )


class CarryParams(_Params):
    """Cooperative carrying: taring, leader/follower switching, safety and the end of the task."""

    tare_s: float = Field(1.0, gt=0, description="Standing time at the start over which the wrist sensors are tared, s.")
    oppose_force_n: float = Field(
        12.0, gt=0, description="A planar force against the predicted direction beyond this means the prediction failed, N."
    )
    oppose_s: float = Field(0.06, ge=0, description="How long the force must oppose before the robot falls back to following, s.")
    follow_hold_s: float = Field(1.0, ge=0, description="After a fallback the robot follows at least this long, s.")
    confident_s: float = Field(0.4, ge=0, description="The prediction must be trusted this long before the robot leads, s.")
    safety_force_n: float = Field(
        180.0, gt=0, description="Planar interaction force beyond which the robot stops its base and the task fails, N."
    )
    partner_stiffness_n_m: float = Field(
        350.0, gt=0,
        description="The robot's model of the partner's arm: its hand lags its intent by force / stiffness, so the "
        "intended position is the object's far end plus the pull over this, N/m (ours; the simulated partner's is 400).",
    )
    lead_by_turning: bool = Field(
        True, description="Leading, take the partner's sideways motion by turning (as a trailer), not by side-stepping."
    )
    rest_s: float = Field(3.0, gt=0, description="Standing still this long after carrying ends the task, s.")
    rest_speed_m_s: float = Field(0.03, gt=0, description="Below this base speed the robot stands, m/s.")
    rest_force_n: float = Field(6.0, gt=0, description="Below this planar force the partner pulls no more, N.")
    min_travel_m: float = Field(0.5, ge=0, description="Distance the base must have moved before standing can end the task, m.")


class WholeBodyParams(_Params):
    """Whole-body kinesthetic guiding: hand forces -> hand velocities -> weighted pseudo-inverse over base, waist and arms."""

    hand_damping_ns_m: float = Field(60.0, gt=0, description="Hand admittance: velocity = force / damping, N s/m.")
    deadband_n: float = Field(3.0, ge=0, description="Hand forces below this are ignored, N.")
    base_weight: float = Field(4.0, gt=0, description="Cost weight of the base's x and y velocities (higher: moves less).")
    yaw_weight: float = Field(4.0, gt=0, description="Cost weight of the base's yaw rate.")
    waist_weight: float = Field(2.0, gt=0, description="Cost weight of the waist (torso_yaw) velocity.")
    arm_weight: float = Field(1.0, gt=0, description="Cost weight of each arm joint velocity.")
    damping: float = Field(0.02, ge=0, description="Damping lambda of the pseudo-inverse (J W^-1 J^T + lambda^2 I), m/s.")
    posture_gain_s: float = Field(
        1.5, ge=0, description="Null-space pull of arms and waist back to the start posture, 1/s: the base takes over large motions."
    )
    max_joint_speed_rad_s: float = Field(1.0, gt=0, description="Largest arm or waist joint speed commanded, rad/s.")
    max_speed_m_s: float = Field(0.8, gt=0, description="Largest base speed commanded, m/s.")
    max_yaw_rate_rad_s: float = Field(0.8, gt=0, description="Largest base yaw rate commanded, rad/s.")
    release_force_n: float = Field(
        5.0, gt=0, description="Below this on both hands the coach has let go (above the deadband: a turned sensor's bias remains), N."
    )
    rest_s: float = Field(2.0, gt=0, description="Without guiding forces this long after being guided, the task ends, s.")
    force_filter_hz: float = Field(10.0, gt=0, description="Cut-off of the first-order low-pass on the hands' tared forces, Hz.")


class BagOfFeaturesParams(_Params):
    """Bag-of-features recognition (second paper, §V-B and §VI): vocabulary, histograms, kNN."""

    n_words: int = Field(1000, ge=2, description="Visual words in the vocabulary (the paper's 1000).")
    vocabulary_features: int = Field(50000, ge=2, description="SIFT descriptors the vocabulary is learned from (the paper's 50000).")
    vocabulary_images: int = Field(25, ge=1, description="Scene images those descriptors come from (the paper's 25).")
    kmeans_iterations: int = Field(100, ge=1, description="Mini-batch k-means passes when learning the vocabulary.")
    k_neighbours: int = Field(3, ge=1, description="Neighbours of the k-nearest-neighbour decision (the paper's 3).")
    hue_bins: int = Field(16, ge=1, description="Hue bins of the colour histogram.")
    saturation_bins: int = Field(4, ge=1, description="Saturation bins of the colour histogram.")
    color_weight: float = Field(
        3.0, ge=0, description="Weight of the colour chi-squared distance against the word one (the paper gives none; "
        "chosen with the two rejection values on validation scenes disjoint from the benchmark's)."
    )
    reject_distance: float = Field(
        1.6, gt=0, description="A query farther than this (combined distance) from every stored view is an unknown object."
    )
    reject_ratio: float = Field(
        1.08, ge=1, description="A query is also unknown when another object's nearest view is less than this many times "
        "as far as the winner's nearest view (an unknown object lies about as far from several known ones); 1 turns it off."
    )


class ObserverParams(_Params):
    """Generalised-momentum observer of external joint torques."""

    gain_per_s: float = Field(
        50.0, gt=0, description="Observer gain K_O, the estimate's bandwidth, 1/s (FACTS: ~50 reads within 0.3 N m of J^T f)."
    )


class StiffnessParams(_Params):
    """Stiffness switching of the reaching arm on external torque (Forte et al. §3.3: threshold 'determined empirically').

    The threshold default sits well above the observer's no-contact reading (below 0.03 N m on this
    simulator, FACTS) and well below a person's push.
    """

    threshold_nm: float = Field(0.8, gt=0, description="External torque on any joint that turns the arm compliant, N m.")
    release_nm: float = Field(0.4, gt=0, description="Every joint below this for quiet_s ends the perturbation, N m.")
    quiet_s: float = Field(0.2, ge=0, description="How long the torque must stay below release_nm, s.")
    min_low_s: float = Field(0.3, ge=0, description="Shortest compliant spell, s.")
    low_kp: float = Field(2.0, ge=0, description="Compliant-mode stiffness gain, s^-2.")
    low_kv: float = Field(6.0, ge=0, description="Compliant-mode damping gain, s^-1.")


class ReachParams(_Params):
    """Reaching and grasping under perturbation (Forte et al. §3.3 on the KUKA LWR, §3.2 on HOAP-3).

    The arm reaches with the generalised grasp primitive of the side it is on; a torque monitor
    turns it compliant when pushed (:class:`StiffnessParams`); while compliant a new DMP is
    generated by MPG from the current state every ``regen_period_s`` (the paper's 0.03 s).
    """

    skill: str = Field("grasp", min_length=1, description="Experience-store skill of the grasp library (`<skill>_left`, `<skill>_right`).")
    store_dir: str = Field("recordings/experience", min_length=1, description="Experience store folder, relative to the working directory.")
    arm: Literal["left", "right"] = Field("right", description="The reaching arm.")
    regen_period_s: float = Field(0.03, gt=0, description="Period of MPG regeneration while perturbed, s (the paper's 0.03 s).")
    side_margin_m: float = Field(
        0.01, ge=0, description="The hand must be this far past the object's centre (along y) for the other side's primitive to be chosen, m (ours: hysteresis)."
    )
    hard_torque_limit_nm: float = Field(
        30.0, gt=0, description="External torque on any joint beyond which the arm stops, compliant, and the task fails, N m (ours)."
    )
    goal_requery_m: float = Field(0.004, ge=0, description="An object estimate that moved farther than this re-queries the goal, m.")
    track_window: int = Field(5, ge=1, description="The object's position is the median of its last this many stereo estimates (against stereo noise).")
    track_match_m: float = Field(
        0.01, gt=0, description="While reaching, a stereo point of the object within this of a point of the first sighting (moved by the "
        "displacement so far) is paired with it; the pairs give the object's displacement, m (ours: the box's points lie ~1 cm apart)."
    )
    track_min_pairs: int = Field(
        3, ge=1, description="With fewer pairs a sighting leaves the estimate as it is; track_window such sightings in a row make the "
        "latest the new reference (its own position) (ours)."
    )
    release_speed_rad_s: float = Field(
        0.1, ge=0, description="While compliant, a joint moving faster than this means the person still moves the arm: the push has not "
        "ended, however small its torque (ours: a compliant arm needs little force to be moved), rad/s."
    )
    track_every_ticks: int = Field(1, ge=1, description="Re-estimate the object from the stereo images every this many ticks (1: every frame).")
    reached_joint_rad: float = Field(0.01, gt=0, description="Largest joint error from the generalised goal that counts as reached, rad.")
    reached_speed_rad_s: float = Field(0.03, gt=0, description="Largest joint speed that counts as reached, rad/s.")
    reach_timeout_s: float = Field(12.0, gt=0, description="Longest a reach may take, s.")
    close_s: float = Field(0.6, gt=0, description="Time given to the gripper to close, s.")
    closed_opening_m: float = Field(0.0, ge=0, description="Gripper opening commanded to grasp, m.")
    open_opening_m: float = Field(0.08, gt=0, description="Gripper opening while reaching, m.")
    lift_fraction: float = Field(0.5, gt=0, le=1, description="Lift: this fraction of the joint-space way from the grasp posture back home.")
    lift_s: float = Field(1.2, gt=0, description="Duration of the lift, s.")
    settle_s: float = Field(0.3, ge=0, description="Still time after the lift before the hold check, s.")
    min_lift_m: float = Field(0.04, gt=0, description="The hand must have risen this much for the hold check, m.")
    min_load_n: float = Field(1.2, gt=0, description="Extra vertical wrist load (the object's weight) that proves a hold, N.")
    return_s: float = Field(2.0, gt=0, description="Duration of the return home, s.")
    retries: int = Field(1, ge=0, description="Failed grasps retried this many times before the task fails.")
    release_s: float = Field(0.8, gt=0, description="Time to open the gripper and back off before a retry, s.")
    prepare_s: float = Field(0.1, ge=0, description="Time given to the gripper to open before a first reach, s.")
    return_settle_s: float = Field(
        0.2, ge=0, description="A return home (before a retry and at the end) counts as done this long after its reference ends, s."
    )


class GraspCoachParams(_Params):
    """The grasp library: reaches coached over a grid of object positions, once approaching the object's left side and once its right.

    The paper coached 144 (72 per side) on the KUKA LWR. The object grid spans ``extent_m`` around
    ``centre_m`` with ``nx`` x ``ny`` positions (72 by default: 9 x 8). Each path is a minimum-jerk
    line from the home hand to the grasp point (the palm ``palm_above_top_m`` over the top of the world's first object, which is moved over the grid)
    plus a bulge ``64 s^3 (1-s)^3 (0, +-lateral, up)`` so the hand comes in from above and from the
    chosen side.
    """

    centre_m: tuple[float, float] = Field((0.58, -0.04), description="Centre of the object grid on the table (x, y), m.")
    extent_m: tuple[float, float] = Field((0.16, 0.14), description="Extent of the object grid along x and y, m.")
    nx: int = Field(9, ge=1, description="Object positions along x.")
    ny: int = Field(8, ge=1, description="Object positions along y.")
    palm_above_top_m: float = Field(0.012, ge=0, description="Palm face above the object's top at the grasp, m.")
    view_height_m: float = Field(
        0.06, ge=0, description="The cameras look at the grid centre this high above the table while coaching, and again while the "
        "robot reaches, so that stereo sees the object from the viewpoint its queries were learned from, m."
    )
    view_tolerance_deg: float = Field(
        0.01, gt=0, description="The reach turns the head to the coaching view until the grid centre is this close to the optical "
        "axis: the coach's own aim converges to about 0.002 deg, and stereo's bias on the small box changes by centimetres "
        "with a view 1-2 deg off (the gaze's usual tolerance), deg (ours)."
    )
    left_lateral_m: float = Field(0.15, ge=0, description="Peak sideways bulge of a left-side approach (towards +y), m.")
    right_lateral_m: float = Field(0.0, ge=0, description="Peak sideways bulge of a right-side approach (towards -y), m.")
    up_m: float = Field(0.15, ge=0, description="Peak upward bulge of either approach, m.")
    reach_s: float = Field(2.5, gt=0, description="Duration of each coached reach, s.")
    hold_s: float = Field(0.3, ge=0, description="Time the coach holds the hand at the grasp point, s.")
    return_s: float = Field(1.0, gt=0, description="Time the robot takes back to its home posture between demonstrations, s.")
    retry_nudge_rad: float = Field(
        0.02, gt=0, description="Where stereo finds too few points of the object from the coaching view, the head turns this much "
        "in pan or tilt (each way in turn) and measures again, then looks from the coaching view again, rad (ours)."
    )


class Params(_Params):
    """All tunables, grouped. World files override fields under ``[params.<group>]``."""

    control: ControlParams = ControlParams()
    head: HeadParams = HeadParams()
    segmentation: SegmentationParams = SegmentationParams()
    stereo: StereoMatchParams = StereoMatchParams()
    gaze: GazeParams = GazeParams()
    look: LookParams = LookParams()
    dmp: DMPParams = DMPParams()
    gp: GPParams = GPParams()
    lwr: LWRParams = LWRParams()
    ik: IKParams = IKParams()
    guiding: GuidingParams = GuidingParams()
    coach: CoachParams = CoachParams()
    plane_ransac: PlaneRansacParams = PlaneRansacParams()
    cylinder_ransac: CylinderRansacParams = CylinderRansacParams()
    xmeans: XMeansParams = XMeansParams()
    hypotheses: HypothesisParams = HypothesisParams()
    rigid_motion: RigidMotionParams = RigidMotionParams()
    accumulation: AccumulationParams = AccumulationParams()
    bag_of_features: BagOfFeaturesParams = BagOfFeaturesParams()
    observer: ObserverParams = ObserverParams()
    stiffness: StiffnessParams = StiffnessParams()
    admittance: AdmittanceParams = AdmittanceParams()
    prediction: PredictionParams = PredictionParams()
    carry: CarryParams = CarryParams()
    whole_body: WholeBodyParams = WholeBodyParams()
    reach: ReachParams = ReachParams()
    grasp_coach: GraspCoachParams = GraspCoachParams()
    push: PushParams = PushParams()
    explore: ExploreParams = ExploreParams()
