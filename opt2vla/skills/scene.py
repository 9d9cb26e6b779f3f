"""What every skill scene shares: the robot on a floor, lights, an overview camera, and a common way to apply
scene parameters to model fields (so one compiled model serves every parameter set, and a batch of simulations can
hold one parameter set each)."""

from __future__ import annotations

import copy
import functools
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np
from pydantic import BaseModel

from opt2vla.robot import model as robot
from opt2vla.skills.appearance import COLOURS, add_materials, material_name
from schemas.dataset import BAND_WORDS, band_of

FieldAccess = Callable[[str], np.ndarray]
"""Returns the writable array of a model field (``MjModel`` attribute name) for one simulation."""
OVERVIEW_CAMERA = "overview"
CONTACT_THRESHOLD_N = 0.5
"""A palm touches when its normal force exceeds this (the appendix's contact test)."""
TABLE_HEIGHT_JITTER_M = 0.01
BOX_PLACEMENT_JITTER_M = 0.03
"""The scene variation around the nominal scenes: tabletop height +-1 cm, box placement +-3 cm."""
SCENE_CONTYPE = robot.SCENE_COLLISION_BITS


def box_offset_variation(rng: np.random.Generator) -> dict[str, float]:
    """A box placed within +-3 cm of its nominal spot in x and y."""
    return {"box_offset_x_m": float(rng.uniform(-1, 1) * BOX_PLACEMENT_JITTER_M),
            "box_offset_y_m": float(rng.uniform(-1, 1) * BOX_PLACEMENT_JITTER_M)}


def model_fields(model: mujoco.MjModel) -> FieldAccess:
    return lambda name: getattr(model, name)


def add_static_box(
    body: mujoco.MjsBody, name: str, half_size: tuple[float, float, float], pos: tuple[float, float, float],
    collide: bool = True,
) -> mujoco.MjsGeom:
    return body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=half_size,
        pos=pos,
        contype=SCENE_CONTYPE if collide else 0,
        conaffinity=SCENE_CONTYPE if collide else 0,
        friction=[0.8, 0.005, 0.0001],
    )


def base_scene_spec() -> mujoco.MjSpec:
    """The G1 standing on a floor, lit, with a third-person overview camera."""
    spec = robot.build_robot_spec()
    spec.modelname = "g1_scene"
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.55, 0.62, 0.70], rgb2=[0.18, 0.2, 0.24], width=64, height=384)
    floor = spec.add_material(name="floor", rgba=[0.42, 0.44, 0.46, 1.0])
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material=floor.name,
        contype=SCENE_CONTYPE, conaffinity=SCENE_CONTYPE,
    )
    eye, target = np.array([-1.0, -1.3, 1.75]), np.array([0.4, 0.0, 0.7])  # over the right shoulder
    forward = target - eye
    right = np.cross(forward, [0.0, 0.0, 1.0])
    spec.worldbody.add_camera(
        name=OVERVIEW_CAMERA, pos=eye, quat=robot.camera_quat(right, np.cross(right, forward)), fovy=45.0
    )
    return spec


@dataclass(frozen=True)
class HandContactFace:
    """Where a hand touches: the surface's outward normal (world frame; the direction of the force the surface
    exerts on the hand, the TO plans' ``HandContact.axis``) and which face of the hand touches it."""

    normal: tuple[float, float, float]
    face: str = "palm"  # or "back" (the shelf push)

    @property
    def palm_axis(self) -> np.ndarray:
        """Where the palm site's +z (the outward palm normal) points when the face lies flat on the surface."""
        n = np.asarray(self.normal, dtype=float)
        return -n if self.face == "palm" else n


@dataclass(frozen=True)
class SceneGroup:
    """The cases of a TO grid that share one scene: solved in order of force, each warm-starting the next."""

    scene: BaseModel
    forces_n: tuple[float, ...]
    stroke_angle_deg: float = 0.0  # a wipe plan's stroke direction (the other plans have none)


class Skill(ABC):
    """A manipulation skill: everything that differs per skill below the TO plans and the controllers: its scene
    (built once, parameters applied to model fields), its scene variation, the hands that work and how they touch,
    its success test and its prompt. A new skill subclasses this in one module and registers itself with
    :func:`register_skill`."""

    name: ClassVar[str]
    title: ClassVar[str]
    """The skill's name in tables and plots."""
    params_type: ClassVar[type[BaseModel]]
    appearances: ClassVar[tuple]
    contact_faces: ClassVar[dict[int, HandContactFace]]
    """The hands that work (0 left, 1 right), each with the surface it touches: these hands' contact force is
    scored, their task read by the success test, their force regulated by the teacher."""
    prompt_template: ClassVar[str]
    """The paper's instruction, with ``{adverb}`` (gently, firmly, strongly) or ``{adjective}`` (the band)."""
    object_body: ClassVar[str | None] = None
    """The free body whose pose the success test reads (None: the task moves no object)."""
    force_scored_last_s: ClassVar[float | None] = None
    """Force is scored only over the reference's last seconds (pickup: the hold); None: wherever it is held."""
    horizon_after_reference_s: ClassVar[float] = 0.0
    """How long a closed-loop episode runs past the reference's end. The paper's horizons are 20 s (pickup), 15 s
    (shelf) and the reference endpoint (wipe) for its ~15 s references; ours are 5.6-9.2 s long, and a pickup's 2 s
    of slack give a late grip time to lift, as the paper's 20 s do."""

    @property
    def evaluated_hands(self) -> tuple[int, ...]:
        """The hands whose contact force is scored and whose task the success test reads."""
        return tuple(sorted(self.contact_faces))

    def prompt(self, force_n: float) -> str:
        """The instruction for a target force: the template with the words of the force's band."""
        return self.prompt_template.format(**BAND_WORDS[band_of(force_n)])

    def force_loop_engaged(self, object_qpos: np.ndarray) -> np.ndarray:
        """(N,) whether the force loop may act in each simulation, given its free bodies' positions (N, k):
        always, unless the task first has to bring an object into contact (the shelf push)."""
        return np.ones(len(object_qpos), dtype=bool)

    @abstractmethod
    def add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the skill's fixed and movable objects at their nominal placement."""

    @abstractmethod
    def apply(self, params: BaseModel, field: FieldAccess) -> None:
        """Write one parameter set into model fields (body placement, masses, materials)."""

    @abstractmethod
    def success(self, scene: dict, ee_pos: np.ndarray, palm_force_n: np.ndarray,
                object_pose: np.ndarray | None) -> bool:
        """The appendix's success test on a non-empty trace: ``ee_pos`` (T, 4, 3) world (palms, then feet),
        ``palm_force_n`` (T, 2), ``object_pose`` (T, 7) position + w, x, y, z quaternion of :attr:`object_body`."""

    @abstractmethod
    def grid_groups(self, grid: BaseModel) -> list[SceneGroup]:
        """The scenes of this skill's TO grid (``schemas.to_generation``), each with its forces in order."""

    @abstractmethod
    def sample_variation(self, rng: np.random.Generator) -> dict[str, object]:
        """Scene parameters other than the appearance, drawn around the nominal scene (the paper's variation)."""

    def appearance_names(self) -> set[str]:
        names: set[str] = set()
        for entry in self.appearances:
            names.update((entry,) if isinstance(entry, str) else entry)
        return names

    def build_spec(self) -> mujoco.MjSpec:
        spec = base_scene_spec()
        spec.modelname = f"g1_{self.name}"
        add_materials(spec, self.appearance_names())
        self.add_objects(spec)
        return spec

    @functools.cached_property
    def nominal_model(self) -> mujoco.MjModel:
        return self.build_spec().compile()

    def make_model(self, params: BaseModel) -> mujoco.MjModel:
        """A model of this scene with ``params`` applied (a copy; the nominal model is compiled once)."""
        model = copy.copy(self.nominal_model)
        self.apply(params, model_fields(model))
        return model

    def default_params(self) -> BaseModel:
        return self.params_type()

    # helpers shared by the skills -------------------------------------------------------------------------------
    def set_material(self, field: FieldAccess, geom_names: tuple[str, ...], appearance: str) -> None:
        model = self.nominal_model
        mat_id = model.material(material_name(appearance)).id
        rgba = COLOURS.get(appearance, (1.0, 1.0, 1.0, 1.0))
        for geom in geom_names:
            gid = model.geom(geom).id
            field("geom_matid")[gid] = mat_id
            field("geom_rgba")[gid] = rgba

    def set_body_pos(self, field: FieldAccess, body: str, pos: np.ndarray) -> None:
        field("body_pos")[self.nominal_model.body(body).id] = pos

    def set_free_body_pose(self, field: FieldAccess, body: str, pos: np.ndarray) -> None:
        """Initial position of a free body (its ``qpos0``; reset starts from ``qpos0``)."""
        model = self.nominal_model
        adr = model.jnt_qposadr[model.body(body).jntadr[0]]
        field("qpos0")[adr : adr + 3] = pos

    def set_body_mass(self, field: FieldAccess, body: str, mass_kg: float) -> None:
        model = self.nominal_model
        bid = model.body(body).id
        nominal = model.body_mass[bid]
        field("body_mass")[bid] = mass_kg
        field("body_inertia")[bid] = model.body_inertia[bid] * (mass_kg / nominal)


_REGISTERED: dict[str, type[Skill]] = {}


def register_skill(skill: type[Skill]) -> type[Skill]:
    """Class decorator: make ``skill`` known to :func:`opt2vla.skills.get_skill` under its ``name``."""
    _REGISTERED[skill.name] = skill
    return skill


def registered_skills() -> dict[str, type[Skill]]:
    return dict(_REGISTERED)
