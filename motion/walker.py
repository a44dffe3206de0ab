"""Seeded parametric walkers: natural-looking straight walks as rotational Motions.

The walker is angle-driven. Sagittal joint angles follow normative gait curves (Perry & Burnfield; Winter)
written as keyframes over the gait cycle and reshaped by the parameters (knee stance/swing flexion, ankle
push-off, stance fraction …); the foot stays flat from loading response to heel rise (ankle rocker); the
pelvis rotates, tilts and drops, the trunk counter-rotates and the arms swing opposite to the legs.

The root is then *solved*, not drawn. Its height comes from the supporting feet (the lowest point of each,
heel or ball, on the floor; the swinging foot is let down so the pelvis sinks into double support) and is
lowered where a planted leg could not reach; its horizontal velocity cancels the velocity of the feet in
contact, weighted from the trailing to the leading foot over double support. A final pass re-solves both
legs with analytic two-bone IK so that each stance foot stays where it landed, on the floor, while swinging
feet clear it. The hip flexion range is solved (secant iterations on one cycle) so that the legs realize
``stride_length_m``, which keeps ``speed = stride_length × cadence / 2`` true of the generated motion, not
only of the parameters. Everything is vectorized over frames.

Conventions: metres, seconds, radians inside (parameters carry their unit in their name: ``_deg``, ``_m``,
``_hz``, ``_s``); walker frame +Z forward, Y up, +X to the walker's left, floor y = 0; the rest pose stands
upright with the arms hanging. Joint names are CMU/MotionBuilder style and map onto the canonical
vocabulary of :mod:`motion.names` (the clavicle is ``LeftCollar``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline
from scipy.ndimage import maximum_filter1d, uniform_filter1d
from scipy.spatial.transform import Rotation

from .errors import GaitwebError
from .motion import Motion
from .names import FEMININITY, GENDERS
from .skeleton import Skeleton


def femininity(gender: str, what: str = "walker gender") -> float:
    """The 0–1 femininity of a presentation; a clear error for anything outside :data:`GENDERS`."""
    if gender not in FEMININITY:
        raise GaitwebError(f"{what} must be one of {', '.join(GENDERS)}, not {gender!r}")
    return FEMININITY[gender]


# Normative sagittal curves, keyframed at % of the cycle from heel strike (toe-off at 62 %), degrees.
# Hip: thigh flexion relative to vertical; knee: flexion; ankle: dorsiflexion (+) / plantarflexion (−).
_NORMATIVE_TOE_OFF = 62.0
_HIP_KEYS = ((0, 25.0), (15, 20.0), (35, 2.0), (52, -12.0), (62, -5.0), (75, 18.0), (87, 27.0))
_ANKLE_KEYS = ((0, 0.0), (8, -7.0), (30, 6.0), (50, 10.0), (62, None), (72, -8.0), (85, 0.0))
_KNEE_PHASES = (0, 15, 40, 50, 62, 73, 87, 97)

JOINTS: tuple[tuple[str, str | None], ...] = (
    ("Hips", None), ("Spine", "Hips"), ("Chest", "Spine"), ("Neck", "Chest"), ("Head", "Neck"),
    ("LeftCollar", "Chest"), ("LeftArm", "LeftCollar"), ("LeftForeArm", "LeftArm"), ("LeftHand", "LeftForeArm"),
    ("RightCollar", "Chest"), ("RightArm", "RightCollar"), ("RightForeArm", "RightArm"),
    ("RightHand", "RightForeArm"),
    ("LeftUpLeg", "Hips"), ("LeftLeg", "LeftUpLeg"), ("LeftFoot", "LeftLeg"), ("LeftToeBase", "LeftFoot"),
    ("RightUpLeg", "Hips"), ("RightLeg", "RightUpLeg"), ("RightFoot", "RightLeg"),
    ("RightToeBase", "RightFoot"),
)
_J = {name: i for i, (name, _) in enumerate(JOINTS)}


@dataclass(frozen=True)
class WalkerParams:
    """Everything that makes one walker's gait; units are in the names.

    ``WalkerParams.random`` documents the ranges it draws from. ``speed_m_s`` is derived
    (stride_length_m × cadence_steps_s / 2); the hip flexion range is solved from the stride.
    """

    height_m: float = 1.75
    leg_ratio: float = 0.53              # hip-joint height / height
    hip_width_ratio: float = 0.10        # distance between hip-joint centres / height
    shoulder_width_ratio: float = 0.23   # distance between shoulder joints / height
    arm_ratio: float = 0.44              # shoulder-to-fingertip length / height
    cadence_steps_s: float = 1.85        # steps per second (both feet count)
    stride_length_m: float = 1.45        # heel strike to the next heel strike of the same foot
    stance_fraction: float = 0.61        # share of the cycle a foot is on the ground
    step_width_m: float = 0.10           # lateral distance between the feet
    toe_out_deg: float = 7.0             # foot progression angle (external rotation at the hip)
    hip_flexion_bias_deg: float = 0.0    # shifts the whole hip curve (+ = more flexed, crouched walk)
    knee_stance_flexion_deg: float = 17.0  # loading-response knee flexion peak
    knee_swing_flexion_deg: float = 60.0   # swing knee flexion peak
    ankle_pushoff_deg: float = 15.0      # plantarflexion at toe-off
    arm_swing_deg: float = 30.0          # shoulder flexion range (peak to peak)
    arm_abduction_deg: float = 8.0       # arms held away from the body
    elbow_flexion_deg: float = 20.0      # mean elbow flexion
    elbow_swing_deg: float = 15.0        # elbow flexion range over the cycle
    pelvis_rotation_deg: float = 4.0     # pelvis yaw amplitude (half range)
    pelvis_tilt_deg: float = 8.0         # mean anterior pelvic tilt
    pelvis_obliquity_deg: float = 4.0    # pelvis drop on the swing side (amplitude)
    thorax_rotation_deg: float = 3.0     # trunk counter-rotation amplitude (world yaw)
    trunk_lean_deg: float = 4.0          # forward lean of the trunk
    lateral_sway_m: float = 0.025        # side-to-side pelvis travel over the stance foot (amplitude)
    head_bob_deg: float = 2.0            # head pitch oscillation amplitude
    asymmetry: float = 0.0               # right leg amplitudes × (1 − a), left × (1 + a); a in [−0.2, 0.2]
    phase_offset: float = 0.0            # phase of the left leg at t = 0, in cycles [0, 1)
    gender: str = "neutral"              # presentation used for the draw: "female", "male" or "neutral"

    @property
    def speed_m_s(self) -> float:
        return self.stride_length_m * self.cadence_steps_s / 2.0

    @property
    def cycle_duration_s(self) -> float:
        """Seconds from a toe-off to the next toe-off of the same foot (two steps)."""
        return 2.0 / self.cadence_steps_s

    def __post_init__(self) -> None:
        checks = {
            "height_m": (1.0, 2.3), "leg_ratio": (0.42, 0.6), "cadence_steps_s": (1.0, 3.0),
            "stride_length_m": (0.3, 2.2), "stance_fraction": (0.5, 0.75), "asymmetry": (-0.3, 0.3),
            "knee_swing_flexion_deg": (20.0, 80.0),
        }
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise GaitwebError(f"walker parameter {name}={value} outside the plausible range [{lo}, {hi}]")
        femininity(self.gender)

    def as_dict(self) -> dict:
        return asdict(self) | {"speed_m_s": self.speed_m_s}

    @classmethod
    def random(cls, seed: int, gender: str | None = None) -> WalkerParams:
        """A plausible adult walker drawn from ``seed``.

        Ranges (mean ± sd, clipped at about 2.5 sd), after gait-laboratory norms for comfortable walking:
        height 1.62 ± 0.07 m (female) / 1.76 ± 0.07 m (male); cadence 1.90 ± 0.10 / 1.80 ± 0.10 steps/s;
        stride 0.83 ± 0.04 × height, so speed = stride × cadence / 2 falls near 1.2–1.45 m/s; stance
        fraction 0.61 ± 0.015; knee swing flexion 60 ± 5°, stance flexion 17 ± 4°; ankle push-off
        15 ± 4°; arm swing 28 ± 8° (female) / 32 ± 8° (male); pelvis rotation 4 ± 1.5°, obliquity 4 ± 1.5° (wider, more rotating
        pelvis for female presentation), trunk lean 4 ± 2°, lateral sway 2.5 ± 0.7 cm, asymmetry ±3 %.
        ``gender=None`` draws female or male with equal odds.
        """
        rng = np.random.default_rng(seed)
        if gender is None:
            gender = "female" if rng.random() < 0.5 else "male"
        female = femininity(gender)

        def draw(mean: float, sd: float) -> float:
            return float(mean + sd * np.clip(rng.standard_normal(), -2.5, 2.5))

        height = draw(1.76 - 0.14 * female, 0.07)
        return cls(
            height_m=height,
            leg_ratio=draw(0.53, 0.01),
            hip_width_ratio=draw(0.095 + 0.012 * female, 0.006),
            shoulder_width_ratio=draw(0.235 - 0.02 * female, 0.008),
            arm_ratio=draw(0.44, 0.01),
            cadence_steps_s=draw(1.80 + 0.10 * female, 0.10),
            stride_length_m=height * draw(0.83, 0.04),
            stance_fraction=draw(0.61, 0.015),
            step_width_m=draw(0.10 - 0.02 * female, 0.02),
            toe_out_deg=draw(8.0 - 2.0 * female, 3.0),
            hip_flexion_bias_deg=draw(0.0, 2.0),
            knee_stance_flexion_deg=draw(17.0, 4.0),
            knee_swing_flexion_deg=draw(60.0, 5.0),
            ankle_pushoff_deg=draw(15.0, 4.0),
            arm_swing_deg=draw(32.0 - 4.0 * female, 8.0),
            arm_abduction_deg=draw(9.0 - 3.0 * female, 2.0),
            elbow_flexion_deg=draw(20.0, 6.0),
            elbow_swing_deg=draw(15.0, 5.0),
            pelvis_rotation_deg=draw(3.5 + 1.5 * female, 1.5),
            pelvis_tilt_deg=draw(8.0 + 2.0 * female, 2.5),
            pelvis_obliquity_deg=draw(3.5 + 1.5 * female, 1.5),
            thorax_rotation_deg=draw(3.0, 1.0),
            trunk_lean_deg=draw(4.0, 2.0),
            lateral_sway_m=draw(0.025, 0.007),
            head_bob_deg=draw(2.0, 0.7),
            asymmetry=draw(0.0, 0.03),
            phase_offset=float(rng.random()),
            gender=gender,
        )


def walker_skeleton(params: WalkerParams) -> Skeleton:
    """The walker's skeleton in its rest pose (upright, arms hanging), from height and proportions."""
    h = params.height_m
    hip_y = params.leg_ratio * h
    thigh, shank = 0.4625 * (hip_y - 0.039 * h), 0.5375 * (hip_y - 0.039 * h)
    ankle_h, foot = 0.039 * h, 0.152 * h
    half_hip, half_shoulder = params.hip_width_ratio * h / 2, params.shoulder_width_ratio * h / 2
    arm = params.arm_ratio * h
    upper, fore, hand = arm * 0.423, arm * 0.332, arm * 0.245
    root_above_hip = 0.04 * h
    torso = 0.82 * h - hip_y - root_above_hip      # root to neck base
    offsets = {
        "Hips": (0.0, hip_y + root_above_hip, 0.0), "Spine": (0.0, 0.25 * torso, -0.01 * h),
        "Chest": (0.0, 0.37 * torso, 0.0), "Neck": (0.0, 0.38 * torso, 0.0), "Head": (0.0, 0.06 * h, 0.01 * h),
        "LeftUpLeg": (half_hip, -root_above_hip, 0.0), "LeftLeg": (0.0, -thigh, 0.0),
        "LeftFoot": (0.0, -shank, 0.0), "LeftToeBase": (0.0, -ankle_h, 0.70 * foot - 0.25 * foot),
        "LeftCollar": (0.02 * h, 0.30 * torso, 0.0), "LeftArm": (half_shoulder - 0.02 * h, -0.02 * h, 0.0),
        "LeftForeArm": (0.0, -upper, 0.0), "LeftHand": (0.0, -fore, 0.0),
    }
    for name in [n for n in offsets if n.startswith("Left")]:
        x, y, z = offsets[name]
        offsets[name.replace("Left", "Right")] = (-x, y, z)
    names = [n for n, _ in JOINTS]
    parents = [-1 if p is None else _J[p] for _, p in JOINTS]
    end_sites = {_J["Head"]: np.array([0.0, 0.12 * h, 0.0])}
    for side in ("Left", "Right"):
        end_sites[_J[f"{side}Hand"]] = np.array([0.0, -hand, 0.0])
        end_sites[_J[f"{side}ToeBase"]] = np.array([0.0, 0.0, 0.30 * foot])
    return Skeleton(names, np.array(parents), np.array([offsets[n] for n in names]), end_sites)


def _heel_offset(params: WalkerParams) -> np.ndarray:
    """Heel contact point in the ankle's frame (below and behind the ankle joint)."""
    return np.array([0.0, -0.039 * params.height_m, -0.25 * 0.152 * params.height_m])


def _periodic_curve(keys: list[tuple[float, float]], stance_fraction: float) -> CubicSpline:
    """Periodic spline through keyframes given in normative % of cycle, remapped so toe-off falls at
    ``stance_fraction``."""
    phases, values = [], []
    for p, v in keys:
        if p <= _NORMATIVE_TOE_OFF:
            phases.append(p / _NORMATIVE_TOE_OFF * stance_fraction)
        else:
            phases.append(stance_fraction + (p - _NORMATIVE_TOE_OFF) / (100 - _NORMATIVE_TOE_OFF)
                          * (1 - stance_fraction))
        values.append(v)
    phases.append(1.0)
    values.append(values[0])
    return CubicSpline(phases, np.radians(values), bc_type="periodic")


def _leg_curves(params: WalkerParams, hip_scale: float) -> tuple[CubicSpline, CubicSpline, CubicSpline]:
    """Hip (thigh from vertical), knee flexion and ankle dorsiflexion as periodic functions of phase."""
    hip_mean = np.mean([v for _, v in _HIP_KEYS])
    hip = [(p, hip_mean + hip_scale * (v - hip_mean) + params.hip_flexion_bias_deg) for p, v in _HIP_KEYS]
    ks, kw = params.knee_stance_flexion_deg, params.knee_swing_flexion_deg
    knee_values = (3.0, ks, 0.25 * ks, 0.5 * ks, 0.63 * kw, kw, 0.42 * kw, 2.0)
    knee = list(zip(_KNEE_PHASES, knee_values, strict=True))
    ankle = [(p, -params.ankle_pushoff_deg if v is None else v) for p, v in _ANKLE_KEYS]
    sf = params.stance_fraction
    return _periodic_curve(hip, sf), _periodic_curve(knee, sf), _periodic_curve(ankle, sf)


def _rotations(params: WalkerParams, skeleton: Skeleton, phase_left: np.ndarray, hip_scale: float) -> np.ndarray:
    """Local joint quaternions (F, J, 4) for the given left-leg phases (cycles, any real numbers)."""
    n = len(phase_left)
    deg = np.radians
    two_pi = 2 * np.pi
    phi = np.mod(phase_left, 1.0)
    hip_curve, knee_curve, ankle_curve = _leg_curves(params, hip_scale)
    sf = params.stance_fraction
    leg_length = skeleton.leg_length() + 0.039 * params.height_m
    tilt = deg(params.pelvis_tilt_deg) + deg(1.5) * np.cos(2 * two_pi * phi)
    yaw = -deg(params.pelvis_rotation_deg) * np.cos(two_pi * phi)
    roll = deg(params.pelvis_obliquity_deg) * np.sin(two_pi * (phi + 0.05))
    sway = params.lateral_sway_m * np.sin(two_pi * (phi - 0.05))
    rot = np.zeros((n, skeleton.n_joints, 4))
    rot[..., 3] = 1.0

    def put(name: str, euler_order: str, *angles: np.ndarray) -> None:
        columns = np.column_stack([np.broadcast_to(a, (n,)) for a in angles])
        rot[:, _J[name]] = Rotation.from_euler(euler_order, columns).as_quat()

    zeros = np.zeros(n)
    put("Hips", "YXZ", yaw, tilt, roll)
    thorax = deg(params.thorax_rotation_deg) * np.cos(two_pi * phi)
    lean = deg(params.trunk_lean_deg)
    spine_pitch = (lean - tilt) / 2
    put("Spine", "YXZ", (thorax - yaw) / 2, spine_pitch, -0.5 * roll)
    put("Chest", "YXZ", (thorax - yaw) / 2, spine_pitch, -0.4 * roll)
    head_pitch = -lean / 2 + deg(params.head_bob_deg) * np.cos(2 * two_pi * (phi - 0.1))
    put("Neck", "YXZ", -0.5 * thorax, head_pitch / 2, -0.1 * roll)
    put("Head", "YXZ", -0.5 * thorax, head_pitch / 2, zeros)
    static_adduction = (params.hip_width_ratio * params.height_m - params.step_width_m) / 2 / leg_length
    for side, sign, offset, scale in (("Left", 1.0, 0.0, 1 + params.asymmetry),
                                      ("Right", -1.0, 0.5, 1 - params.asymmetry)):
        leg_phase = np.mod(phi - offset, 1.0)
        thigh = scale * hip_curve(leg_phase)
        knee = scale * knee_curve(leg_phase)
        # foot flat from loading response to heel rise: the shank rolls over the planted foot (ankle rocker)
        flat = _smoothstep((leg_phase / sf - 0.08) / 0.12) * _smoothstep((0.72 - leg_phase / sf) / 0.1)
        ankle = (1 - flat) * scale * ankle_curve(leg_phase) + flat * (knee - thigh)
        # frontal plane: feet at step width, pelvis swaying over the stance foot, pelvis roll undone
        frontal = -sign * static_adduction - sway / leg_length - roll
        put(f"{side}UpLeg", "ZXY", frontal, -(thigh + tilt), sign * deg(params.toe_out_deg) - yaw)
        put(f"{side}Leg", "X", knee)
        put(f"{side}Foot", "X", -ankle)
        arm_phase = leg_phase - 0.05
        shoulder = -deg(params.arm_swing_deg) / 2 * np.cos(two_pi * arm_phase)
        elbow = deg(params.elbow_flexion_deg) - deg(params.elbow_swing_deg) / 2 * np.cos(two_pi * (arm_phase - 0.05))
        put(f"{side}Collar", "Z", sign * deg(1.5) * np.cos(two_pi * arm_phase))
        put(f"{side}Arm", "ZX", sign * deg(params.arm_abduction_deg), -(shoulder + lean))
        put(f"{side}ForeArm", "X", -elbow)
    return rot


_FEET = ("Left", "Right")
_CONTACT_M = 0.002          # a foot point this close to the floor is in contact
_SWING_CLEARANCE_M = 0.012  # least height of the swinging foot at mid-swing
_KNEE_SOFTNESS_M = 0.012    # the pelvis rides this much below straight-leg height (a soft stance knee)
_MIN_KNEE_DEG = 4.0         # a planted leg never straightens beyond this knee flexion
_RELEASE_S = 0.2            # after lift-off the stance correction fades out over this time


def foot_points(params: WalkerParams, motion: Motion) -> np.ndarray:
    """World heel and ball positions (F, 2 feet, 2 points, 3) of a walker motion."""
    pos, glob = motion.world_positions(), motion.global_rotation_matrices()
    heel = _heel_offset(params)
    feet = []
    for side in _FEET:
        ankle = _J[f"{side}Foot"]
        feet.append(np.stack([pos[:, ankle] + glob[:, ankle] @ heel, pos[:, _J[f"{side}ToeBase"]]], axis=1))
    return np.stack(feet, axis=1)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _leg_phases(phase_left: np.ndarray) -> np.ndarray:
    """Phase of each leg (F, 2) in [0, 1), 0 = heel strike; the right leg runs half a cycle behind."""
    return np.mod(np.column_stack([phase_left, phase_left - 0.5]), 1.0)


def _support_weights(leg_phase: np.ndarray, stance_fraction: float) -> np.ndarray:
    """Share of the body's support carried by each leg (F, 2): weight moves from the trailing to the
    leading foot over double support, so the shares sum to 1."""
    double = stance_fraction - 0.5
    in_stance = leg_phase < stance_fraction
    return in_stance * _smoothstep(leg_phase / double) * _smoothstep((stance_fraction - leg_phase) / double)


def _height_slack(leg_phase: np.ndarray, stance_fraction: float) -> np.ndarray:
    """How far (m) each foot may float above the floor while the pelvis height is chosen (F, 2): none in
    stance, growing through pre-swing, large in swing and shrinking to none at the coming heel strike,
    so that the pelvis sinks smoothly into double support."""
    big, pre, terminal = 0.10, 0.10, 0.20
    rising = big * ((leg_phase - (stance_fraction - pre)) / pre).clip(0.0, 1.0) ** 2
    falling = big * ((1.0 - leg_phase) / terminal).clip(0.0, 1.0) ** 2
    return np.where(leg_phase < stance_fraction, rising, np.minimum(big, falling))


def _solve_root(params: WalkerParams, rot: np.ndarray, skeleton: Skeleton, fps: float,
                leg_phase: np.ndarray) -> np.ndarray:
    """Root path (F, 3): height from the supporting feet (lowest point of each on the floor), horizontal
    velocity cancelling the velocity of the supporting feet's contact points."""
    rel = Motion(skeleton, fps, rotations=rot, root_positions=np.zeros((len(rot), 3)))
    points = foot_points(params, rel)                                   # (F, 2, 2, 3)
    low = points[..., 1].min(axis=2)                                     # (F, 2)
    height = -(low - _height_slack(leg_phase, params.stance_fraction)).max(axis=1) - _KNEE_SOFTNESS_M
    contact = _contact_velocity(points, fps)
    weights = _support_weights(leg_phase, params.stance_fraction)
    root_velocity = -(weights[:, :, None] * contact[..., [0, 2]]).sum(axis=1)
    horizontal = cumulative_trapezoid(root_velocity, dx=1.0 / fps, axis=0, initial=0.0)
    return np.column_stack([horizontal[:, 0], height, horizontal[:, 1]])


def _contact_velocity(points: np.ndarray, fps: float) -> np.ndarray:
    """Velocity (F, 2, 3) of each foot's lower point (heel or ball), blended where both are level."""
    heights = points[..., 1]
    weights = np.exp(-(heights - heights.min(axis=2, keepdims=True)) / 0.0005)
    weights /= weights.sum(axis=2, keepdims=True)
    return (weights[..., None] * np.gradient(points, 1.0 / fps, axis=0)).sum(axis=2)


def _foot_targets(params: WalkerParams, motion: Motion, leg_phase: np.ndarray) -> np.ndarray:
    """Ankle displacement (F, 2, 3) that plants each foot: in stance its contact point is held where it
    touched down and on the floor; in swing the foot is kept above the floor and the stance correction
    is eased out over ``_RELEASE_S``."""
    fps, n = motion.fps, motion.n_frames
    points = foot_points(params, motion)
    low = points[..., 1].min(axis=2)
    velocity = _contact_velocity(points, fps)
    stance = leg_phase < params.stance_fraction
    hold = _smoothstep((params.stance_fraction - leg_phase) / 0.05) * stance
    shift = np.zeros((n, 2, 3))
    frames = np.arange(n)
    # the foot's horizontal motion is cancelled through stance, easing in over the last 5 % of swing so
    # that the heel lands without sliding
    lock = np.where(stance, 1.0, _smoothstep((leg_phase - 0.95) / 0.05))
    for f in range(2):
        moving = velocity[:, f] * lock[:, f, None]
        moving[:, 1] = 0.0
        travelled = cumulative_trapezoid(moving, dx=1.0 / fps, axis=0, initial=0.0)
        starts, ends = _runs(lock[:, f] > 0)
        for first, last in zip(starts, ends, strict=True):      # one pass per step, not per frame
            shift[first:last + 1, f] = -(travelled[first:last + 1] - travelled[first])
            release = frames[last + 1:last + 1 + int(np.ceil(_RELEASE_S * fps))]
            shift[release, f] += shift[last, f] * _smoothstep(1.0 - (release - last) / (_RELEASE_S * fps))[:, None]
    swing = np.clip((leg_phase - params.stance_fraction) / (1 - params.stance_fraction), 0.0, 1.0)
    clearance = _SWING_CLEARANCE_M * np.sqrt(np.sin(np.pi * swing))    # lands at heel strike, not before
    shift[..., 1] = hold * -low + (1 - hold) * np.maximum(0.0, clearance - low)
    return shift


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last index of every run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return edges[0::2], edges[1::2] - 1


def _reach_deficit(params: WalkerParams, motion: Motion, leg_phase: np.ndarray) -> np.ndarray:
    """How far (F,) the pelvis must come down so that both planted feet stay within reach of a leg
    that keeps at least ``_MIN_KNEE_DEG`` of knee flexion (smoothed, never below the need)."""
    shift = _foot_targets(params, motion, leg_phase)
    pos = motion.world_positions()
    sk = motion.skeleton
    need = np.zeros(motion.n_frames)
    for f, side in enumerate(_FEET):
        hip, knee, ankle = (_J[f"{side}UpLeg"], _J[f"{side}Leg"], _J[f"{side}Foot"])
        thigh, shank = np.linalg.norm(sk.offsets[knee]), np.linalg.norm(sk.offsets[ankle])
        reach = np.sqrt(thigh**2 + shank**2 + 2 * thigh * shank * np.cos(np.radians(_MIN_KNEE_DEG)))
        to_target = pos[:, ankle] + shift[:, f] - pos[:, hip]
        down = np.maximum(-to_target[:, 1], 1e-6)
        across = np.linalg.norm(to_target[:, [0, 2]], axis=1)
        fits_down = np.sqrt(np.maximum(reach**2 - across**2, 0.0))
        need = np.maximum(need, np.where(leg_phase[:, f] < params.stance_fraction, down - fits_down, 0.0))
    window = max(1, int(round(0.15 * motion.fps)))
    return uniform_filter1d(maximum_filter1d(np.maximum(need, 0.0), window), window)


def _lock_feet(params: WalkerParams, motion: Motion, leg_phase: np.ndarray) -> np.ndarray:
    """Local rotations with both legs re-solved (analytic two-bone IK, foot orientation kept) so that the
    feet are planted in stance and clear the floor in swing."""
    rot = motion.rotations.copy()
    shift = _foot_targets(params, motion, leg_phase)
    pos, glob = motion.world_positions(), motion.global_rotation_matrices()
    for f, side in enumerate(_FEET):
        hip, knee, ankle = (_J[f"{side}UpLeg"], _J[f"{side}Leg"], _J[f"{side}Foot"])
        hip_rot, knee_rot = _two_bone_ik(pos[:, hip], pos[:, knee], pos[:, ankle], pos[:, ankle] + shift[:, f],
                                         Rotation.from_matrix(glob[:, hip]), Rotation.from_matrix(glob[:, knee]))
        rot[:, hip] = (Rotation.from_quat(rot[:, hip]) * hip_rot).as_quat()
        rot[:, knee] = (Rotation.from_quat(rot[:, knee]) * knee_rot).as_quat()
    new_glob = motion.copy(rotations=rot).global_rotation_matrices()
    for side in _FEET:      # keep each foot's world orientation: ankle local = shank⁻¹ · old foot
        knee, ankle = _J[f"{side}Leg"], _J[f"{side}Foot"]
        rot[:, ankle] = (Rotation.from_matrix(new_glob[:, knee]).inv() * Rotation.from_matrix(glob[:, ankle])).as_quat()
    return rot


def _two_bone_ik(a: np.ndarray, b: np.ndarray, c: np.ndarray, target: np.ndarray, a_global: Rotation,
                 b_global: Rotation) -> tuple[Rotation, Rotation]:
    """Extra local rotations of joints a (hip) and b (knee) that move the end c (ankle) onto ``target``,
    keeping the bend plane (after D. Holden's analytic two-joint IK), vectorized over frames."""
    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)

    def angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.arccos(np.clip(np.sum(unit(u) * unit(v), axis=-1), -1.0, 1.0))

    lab, lcb = np.linalg.norm(b - a, axis=-1), np.linalg.norm(c - b, axis=-1)
    lat = np.clip(np.linalg.norm(target - a, axis=-1), 1e-4, lab + lcb - 1e-4)
    ac_ab_0, ba_bc_0, ac_at_0 = angle(c - a, b - a), angle(a - b, c - b), angle(c - a, target - a)
    ac_ab_1 = np.arccos(np.clip((lcb**2 - lab**2 - lat**2) / (-2 * lab * lat), -1, 1))
    ba_bc_1 = np.arccos(np.clip((lat**2 - lab**2 - lcb**2) / (-2 * lab * lcb), -1, 1))
    axis0 = unit(np.cross(c - a, b - a))
    axis1 = unit(np.cross(c - a, target - a))

    def about(global_rot: Rotation, axis: np.ndarray, theta: np.ndarray) -> Rotation:
        return Rotation.from_rotvec(global_rot.inv().apply(axis) * theta[:, None])

    hip = about(a_global, axis0, ac_ab_1 - ac_ab_0) * about(a_global, axis1, ac_at_0)
    return hip, about(b_global, axis0, ba_bc_1 - ba_bc_0)


def _flatten_toes(rot: np.ndarray, skeleton: Skeleton, fps: float) -> np.ndarray:
    """Bend the toes up when the heel is raised so that they stay level with the floor."""
    rel = Motion(skeleton, fps, rotations=rot, root_positions=np.zeros((len(rot), 3)))
    glob = rel.global_rotation_matrices()
    out = rot.copy()
    for side in _FEET:
        forward = glob[:, _J[f"{side}Foot"]] @ np.array([0.0, 0.0, 1.0])
        pitch_down = np.maximum(0.0, -np.arcsin(np.clip(forward[:, 1], -1, 1)))
        out[:, _J[f"{side}ToeBase"]] = Rotation.from_euler("X", -pitch_down[:, None]).as_quat()
    return out


def _stride_of(params: WalkerParams, skeleton: Skeleton, hip_scale: float, fps: float) -> float:
    """Forward distance the solved root travels over one cycle with this hip scale."""
    n = int(round(params.cycle_duration_s * fps))
    phase = np.arange(n + 1) / n
    rot = _rotations(params, skeleton, phase, hip_scale)
    root = _solve_root(params, rot, skeleton, n / params.cycle_duration_s, _leg_phases(phase))
    return float(root[-1, 2] - root[0, 2])


def _solve_hip_scale(params: WalkerParams, skeleton: Skeleton) -> float:
    """Hip-range scale at which the legs realize the requested stride (secant iterations)."""
    fps = 120.0
    s0, s1 = 0.8, 1.2
    f0 = _stride_of(params, skeleton, s0, fps) - params.stride_length_m
    f1 = _stride_of(params, skeleton, s1, fps) - params.stride_length_m
    for _ in range(8):
        if abs(f1) < 1e-4 or f1 == f0:
            break
        s0, s1, f0 = s1, s1 - f1 * (s1 - s0) / (f1 - f0), f1
        s1 = float(np.clip(s1, 0.2, 3.0))
        f1 = _stride_of(params, skeleton, s1, fps) - params.stride_length_m
    if abs(f1) > 0.02:
        raise GaitwebError(f"walker: cannot realize a stride of {params.stride_length_m:.2f} m with these legs")
    return s1


def generate_walker(params_or_seed: WalkerParams | int, *, duration_s: float = 6.0, fps: float = 60.0,
                    gender: str | None = None) -> Motion:
    """A straight walk of ``duration_s`` seconds at ``fps`` by the walker ``params_or_seed`` (a seed draws
    ``WalkerParams.random(seed, gender)``). Rotational Motion in the walker frame; ``meta`` holds the
    parameters, the solved hip range and the generator's own foot contacts (``true_events``)."""
    from_seed = isinstance(params_or_seed, int | np.integer)
    if gender is not None and not from_seed:
        raise GaitwebError("generate_walker: gender applies to drawing parameters from a seed, not to WalkerParams")
    params = WalkerParams.random(int(params_or_seed), gender) if from_seed else params_or_seed
    if not isinstance(params, WalkerParams):
        raise GaitwebError(f"generate_walker takes WalkerParams or a seed, not {type(params_or_seed).__name__}")
    if not (duration_s > 0 and fps > 0):
        raise GaitwebError(f"walker duration and frame rate must be positive (got {duration_s} s, {fps} Hz)")
    skeleton = walker_skeleton(params)
    hip_scale = _solve_hip_scale(params, skeleton)
    n = int(np.floor(duration_s * fps + 1e-9)) + 1
    phase = params.phase_offset + np.arange(n) / fps / params.cycle_duration_s
    rot = _rotations(params, skeleton, phase, hip_scale)
    leg_phase = _leg_phases(phase)
    root = _solve_root(params, rot, skeleton, fps, leg_phase)
    motion = Motion(skeleton, fps, rotations=rot, root_positions=root, format="walker",
                    source=f"walker(seed={int(params_or_seed)})" if from_seed else "walker(params)")
    root[:, 1] -= _reach_deficit(params, motion, leg_phase)
    motion = motion.copy(root_positions=root)
    motion = motion.copy(rotations=_flatten_toes(_lock_feet(params, motion, leg_phase), skeleton, fps))
    motion.meta.update({
        "walker": params.as_dict(),
        "hip_flexion_range_deg": float(hip_scale * np.ptp([v for _, v in _HIP_KEYS])),
        "true_events": foot_contacts(params, motion),
    })
    return motion


def foot_contacts(params: WalkerParams, motion: Motion) -> list[tuple[str, str, float]]:
    """Touch-downs (heel strikes) and lift-offs (toe-offs) of a walker motion as (foot, kind, time_s),
    read from its feet: a foot is in contact while its heel or ball is within 2 mm of the floor. Times
    are interpolated between frames on the foot's height; contacts cut by the clip ends are left out."""
    points = foot_points(params, motion)
    events = []
    for f, foot in enumerate(("left", "right")):
        height = points[:, f, :, 1].min(axis=1) - _CONTACT_M
        starts, ends = _runs(height < 0)
        for first in starts[starts > 0]:
            events.append((foot, "heel_strike", _crossing(height, first - 1, motion.fps)))
        for last in ends[ends < len(height) - 1]:
            events.append((foot, "toe_off", _crossing(height, last, motion.fps)))
    return sorted(events, key=lambda e: e[2])


def _crossing(height: np.ndarray, i: int, fps: float) -> float:
    """Time at which ``height`` crosses zero between frames i and i + 1 (linear interpolation)."""
    h0, h1 = height[i], height[i + 1]
    return float((i + h0 / (h0 - h1)) / fps)


def with_changes(params: WalkerParams, **changes) -> WalkerParams:
    """A copy of ``params`` with some fields replaced (validated again)."""
    unknown = set(changes) - {f.name for f in fields(WalkerParams)}
    if unknown:
        raise GaitwebError(f"unknown walker parameters: {', '.join(sorted(unknown))}")
    return replace(params, **changes)
