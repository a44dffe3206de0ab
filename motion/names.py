"""Canonical humanoid joint vocabulary and the alias table for names that real files use.

Names are matched after normalization: any ``namespace:`` or ``Armature|`` prefix is dropped
(``mixamorig:LeftUpLeg``), and so are exporters' prefixes (``Character1_``, ``Bip01 ``; see NAME_PREFIX),
case is ignored, and ``-``, ``_``, spaces and dots are removed (``Hip-Left`` == ``hipleft``).
"""

from __future__ import annotations

import re
from functools import lru_cache

import numpy as np

CANONICAL_JOINTS: tuple[str, ...] = (
    "pelvis", "spine", "chest", "neck", "head",
    "left_hip", "left_knee", "left_ankle", "left_toe",
    "right_hip", "right_knee", "right_ankle", "right_toe",
    "left_clavicle", "left_shoulder", "left_elbow", "left_wrist", "left_hand",
    "right_clavicle", "right_shoulder", "right_elbow", "right_wrist", "right_hand",
)

# Names whose meaning is the same on both sides; written with {S} = Left/Right, {s} = l/r, {X} = L/R.
# Bandai-Namco writes UpperLeg_L … Toes_L and Shoulder_L (its clavicle) … Hand_L.
_SIDED_ALIASES: dict[str, tuple[str, ...]] = {
    "hip": ("{S}UpLeg", "{S}Hip", "{S}Thigh", "{s}femur", "Hip{S}", "{S}UpperLeg", "{S}_Hip", "{X}Thigh",
            "{S}Femur", "Thigh{S}", "UpperLeg{S}", "{s}_hip", "{X}_Thigh", "{S}LegUpper", "UpperLeg_{X}"),
    "knee": ("{S}Leg", "{S}Knee", "{s}tibia", "Knee{S}", "{S}Shin", "{S}LowerLeg", "{S}Calf", "{X}Calf",
             "{s}_knee", "Shin{S}", "{S}LegLower", "LowerLeg_{X}"),
    "ankle": ("{S}Foot", "{S}Ankle", "{s}foot", "Ankle{S}", "{s}_ankle", "{X}Foot", "Foot_{X}"),
    "toe": ("{S}ToeBase", "{S}Toe", "{s}toes", "Foot{S}", "{S}Toes", "{S}Toe_End", "{s}_toe", "{S}Ball",
            "{X}Toe0", "{S}ToeBase_End", "Toes_{X}"),
    "clavicle": ("{S}Shoulder_Clavicle", "{S}Clavicle", "{S}Collar", "{s}clavicle", "ShoulderClavicle{S}",
                 "{X}Clavicle", "{s}_collar", "{s}_clavicle", "Shoulder_{X}"),
    "shoulder": ("{S}Arm", "{S}UpperArm", "{s}humerus", "Shoulder{S}", "{S}ArmUpper", "{X}UpperArm",
                 "{s}_shoulder", "UpperArm{S}", "Should{X}", "UpperArm_{X}"),
    "elbow": ("{S}ForeArm", "{S}Elbow", "{s}radius", "Elbow{S}", "{S}LowerArm", "{S}ArmLower", "{X}Forearm",
              "{s}_elbow", "ForeArm{S}", "LowerArm{S}", "LowerArm_{X}"),
    "wrist": ("{s}wrist", "Wrist{S}", "{S}Wrist", "{s}_wrist"),
    "hand": ("{S}Hand", "{s}hand", "Hand{S}", "{S}Palm", "{s}_hand", "Hand_{X}"),
}

_CENTRAL_ALIASES: dict[str, tuple[str, ...]] = {
    "pelvis": ("Hips", "Hip", "Pelvis", "root", "HipCenter", "SpineBase", "Hips_JNT", "Root_Hips", "joint_Hips",
               "Hip-centro"),
    "spine": ("Spine", "LowerBack", "Spine1", "SpineMid", "Abdomen", "Torso", "Waist", "spine_01"),
    "chest": ("Chest", "UpperBack", "Spine2", "Chest2", "thorax", "SpineShoulder", "Spine3", "UpperChest",
              "spine_02", "Chest1"),
    "neck": ("Neck", "LowerNeck", "Neck1", "ShoulderCenter", "neck_01", "Neck2"),
    "head": ("Head", "upperneck", "head_JNT"),
}

# When a file has several names that map to one canonical joint, the first listed wins.
_PRIORITY: dict[str, tuple[str, ...]] = {
    "spine": ("spine", "lowerback", "spine1", "spinemid", "abdomen", "torso", "waist", "spine01"),
    "chest": ("chest", "spine2", "upperback", "thorax", "spineshoulder", "spine3", "chest2", "upperchest",
              "spine02", "chest1"),
    "neck": ("neck", "lowerneck", "neck1", "shouldercenter", "neck01", "neck2"),
    "head": ("head", "upperneck", "headjnt"),
    "pelvis": ("hips", "pelvis", "hip", "hipcenter", "spinebase", "hipcentro", "root", "hipsjnt", "roothips",
               "jointhips"),
    # MotionBuilder/Mixamo files have both LeftShoulder (the clavicle) and LeftArm (the humerus)
    **{f"{side}_shoulder": (f"{side}arm", f"{side}upperarm") for side in ("left", "right")},
}


#: Exporters' name prefixes dropped before alias lookup: MotionBuilder's character namespace written with an
#: underscore (``Character1_Hips``), Mixamo's written with an underscore (``mixamorig_Hips``), 3ds Max
#: biped (``Bip01 L Thigh``), Bandai-Namco's ``joint_``. ``ns:`` and Blender's ``Armature|`` paths are cut.
NAME_PREFIX = re.compile(r"^(character\d*_|mixamorig\d*_|bip\d+[ _]|joint_)", flags=re.IGNORECASE)


@lru_cache(maxsize=4096)
def normalize(name: str) -> str:
    """Normalized spelling used for alias lookup (no namespace or exporter prefix, lower case, no
    separators); remembered per name, since every file of a format repeats the same few dozen names."""
    name = re.split(r"[:|]", name)[-1]
    name = NAME_PREFIX.sub("", name)
    return re.sub(r"[\s_\-.]", "", name).lower()


def _build_alias_table() -> dict[str, str]:
    table: dict[str, str] = {}
    for canonical, names in _CENTRAL_ALIASES.items():
        for n in names:
            table.setdefault(normalize(n), canonical)
    for part, patterns in _SIDED_ALIASES.items():
        for side, s, x in (("left", "l", "L"), ("right", "r", "R")):
            for pattern in patterns:
                spelled = pattern.format(S=side.capitalize(), s=s, X=x)
                table.setdefault(normalize(spelled), f"{side}_{part}")
    for c in CANONICAL_JOINTS:
        table[normalize(c)] = c
    return table


ALIASES: dict[str, str] = _build_alias_table()


def canonical_name(name: str) -> str | None:
    """The canonical joint a file's joint name stands for, or None for joints outside the vocabulary."""
    return ALIASES.get(normalize(name))


def priority(name: str) -> int:
    """Rank among names that map to the same canonical joint (lower wins)."""
    canonical = canonical_name(name)
    order = _PRIORITY.get(canonical or "", ())
    n = normalize(name)
    return order.index(n) if n in order else len(order)


def mirror_name(name: str) -> str:
    """The joint name of the other side (LeftArm ↔ RightArm, lfemur ↔ rfemur, HipLeft ↔ HipRight)."""
    swaps = ((r"Left", "Right"), (r"left", "right"), (r"LEFT", "RIGHT"))
    for a, b in swaps:
        if a in name:
            return name.replace(a, b)
        if b in name:
            return name.replace(b, a)
    canonical = canonical_name(name)
    if canonical and canonical.startswith(("left_", "right_")):
        # single-letter prefixes used by ASF (lfemur) and others (L_Thigh)
        m = re.match(r"^([A-Za-z0-9]*:)?([lLrR])([_A-Z]?.*)$", name)
        if m:
            prefix, letter, rest = m.group(1) or "", m.group(2), m.group(3)
            other = {"l": "r", "r": "l", "L": "R", "R": "L"}[letter]
            return f"{prefix}{other}{rest}"
    return name


#: MediaPipe / BlazePose's 33 pose landmarks, in the model's output order.
MEDIAPIPE_POSE_LANDMARKS: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye", "right_eye_outer",
    "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "left_pinky", "right_pinky", "left_index", "right_index",
    "left_thumb", "right_thumb", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)

#: Canonical joint → the MediaPipe landmarks whose mean stands for it, with weights along the torso for
#: the joints the model has no landmark for (spine and chest between mid-hip and mid-shoulder; the neck a
#: little above the shoulder line). ``toe`` is the foot index (ball of the foot).
MEDIAPIPE_TO_CANONICAL: dict[str, dict[str, float]] = {
    "pelvis": {"left_hip": 0.5, "right_hip": 0.5},
    "spine": {"left_hip": 0.325, "right_hip": 0.325, "left_shoulder": 0.175, "right_shoulder": 0.175},
    "chest": {"left_hip": 0.125, "right_hip": 0.125, "left_shoulder": 0.375, "right_shoulder": 0.375},
    "neck": {"left_shoulder": 0.5, "right_shoulder": 0.5},
    "head": {"left_ear": 0.5, "right_ear": 0.5},
    **{f"{side}_{part}": {f"{side}_{landmark}": 1.0}
       for side in ("left", "right")
       for part, landmark in (("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"), ("toe", "foot_index"),
                              ("shoulder", "shoulder"), ("elbow", "elbow"), ("wrist", "wrist"))},
    **{f"{side}_hand": {f"{side}_index": 0.5, f"{side}_pinky": 0.5} for side in ("left", "right")},
}


def landmark_weights(landmarks: tuple[str, ...], mapping: dict[str, dict[str, float]]) -> tuple[list[str], np.ndarray]:
    """(canonical names, (joints, landmarks) weight matrix) so that ``weights @ landmark_positions`` gives
    the canonical joints of a pose estimator's output (each row sums to 1)."""
    index = {name: i for i, name in enumerate(landmarks)}
    names = [c for c in CANONICAL_JOINTS if c in mapping]
    weights = np.zeros((len(names), len(landmarks)))
    for row, canonical in enumerate(names):
        for landmark, w in mapping[canonical].items():
            weights[row, index[landmark]] = w
    return names, weights / weights.sum(axis=1, keepdims=True)


#: Presentations a walker (and an avatar) is drawn for, and how feminine each is on the 0–1 scale that
#: shapes body proportions and gait.
FEMININITY = {"female": 1.0, "male": 0.0, "neutral": 0.5}
GENDERS = tuple(FEMININITY)
