"""Robot models: a URDF plus a TOML sidecar in ``simulator/robot/models/``, read into a RobotSpec.

The URDF holds the kinematic chain (links, joints, joint limits) and the shapes: collision
shapes are convex primitives; visuals are primitives or meshes built at load from the
dimensions the URDF gives (``<mesh filename="soe:NAME" scale="x y z"/>``, see
:mod:`simulator.robot.visual`), each with a URDF material. The sidecar ``NAME.toml`` holds
what a URDF cannot say: joint speeds and accelerations and the control axis that drives each
joint, the carrier's driving figures, the nozzle link and jet axis with its oscillation, the
lights, the ranges of the pump, accelerator and air settings, the links checked for contact
with the rock, the specular strength of each material, and the default control mappings.
Adding a robot is adding these two files; :func:`load_spec` checks that they agree and says
clearly what is wrong when they don't.

Units: the sidecar speaks degrees and metres (what a datasheet gives); a RobotSpec is SI
(radians, metres, seconds).
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from simulator.controls.mapping import DEVICES
from simulator.controls.state import MACHINE_AXES
from simulator.robot.visual import BUILDERS, builder_name

MODELS_DIR = Path(__file__).resolve().parent / "models"
SETTINGS = ("pump_m3h", "accelerator_pct", "air_pressure_bar")
DEFAULT_SPECULAR = 0.3  # a material the sidecar's [materials] does not list


class RobotSpecError(ValueError):
    """A robot model whose files are missing pieces or disagree; the message says which."""


class UnknownRobotError(KeyError):
    """No model of that name in ``simulator/robot/models/``."""


@dataclass(frozen=True)
class Shape:
    """One visual or collision primitive of a link, in the link frame.

    kind   : "box", "cylinder" (axis along its local z), "sphere" or (visuals only) "mesh"
    size   : box (sx, sy, sz) full extents; cylinder (radius, length, 0); sphere (radius, 0, 0);
             mesh (sx, sy, sz) its overall size (the URDF's scale), m
    xyz    : (3,) offset, m;  rpy : (3,) roll-pitch-yaw, rad (URDF convention)
    rgba   : colour (visuals; collisions carry grey)
    mesh   : the visual mesh's builder (:data:`simulator.robot.visual.BUILDERS`), "" otherwise
    material : the URDF material's name ("" when the colour is given inline or not at all)
    specular : the material's specular strength 0..1 (the sidecar's [materials])
    """

    link: str
    kind: str
    size: tuple[float, float, float]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    mesh: str = ""
    material: str = ""
    specular: float = DEFAULT_SPECULAR

    def rotation(self) -> np.ndarray:
        """(3, 3) rotation of the shape frame in the link frame."""
        return rpy_matrix(self.rpy)


@dataclass(frozen=True)
class JointSpec:
    """A moving joint.

    kind      : "revolute", "prismatic" or "continuous"
    control   : the ControlState axis that drives it
    speed     : top speed, rad/s or m/s;  accel : acceleration, rad/s² or m/s²
    lower, upper : limits, rad or m (-inf / inf for a continuous joint)
    home      : starting position, rad or m
    child     : the link the joint moves
    """

    name: str
    kind: str
    control: str
    speed: float
    accel: float
    lower: float
    upper: float
    home: float
    child: str


@dataclass(frozen=True)
class CarrierSpec:
    """The carrier's driving: top speed m/s, acceleration m/s², steering angle and rate (rad,
    rad/s) and wheelbase m (bicycle model)."""

    max_speed_m_s: float
    accel_m_s2: float
    max_steer_rad: float
    steer_rate_rad_s: float
    wheelbase_m: float


@dataclass(frozen=True)
class NozzleSpec:
    """The nozzle: its link, the jet origin and direction in that link's frame, and the
    oscillation (half-angle rad of the circle the jet axis sweeps, frequency Hz)."""

    link: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    oscillation_rad: float
    oscillation_hz: float


@dataclass(frozen=True)
class LightSpec:
    """A lamp on the robot: link, position and direction in the link frame, cone half-angle
    (deg) and luminous flux (lm)."""

    name: str
    link: str
    origin: tuple[float, float, float]
    direction: tuple[float, float, float]
    cone_deg: float
    lumen: float


@dataclass(frozen=True)
class RobotSpec:
    """Everything known about a robot model before it is put into a simulation."""

    name: str
    title: str
    description: str
    urdf_path: Path
    base_link: str
    links: tuple[str, ...]
    joints: tuple[JointSpec, ...]
    carrier: CarrierSpec
    nozzle: NozzleSpec
    lights: tuple[LightSpec, ...]
    settings: dict[str, tuple[float, float]]
    contact_links: tuple[str, ...]
    contact_margin_m: float
    warning_m: float
    controls: dict[str, str]
    visuals: tuple[Shape, ...]
    collisions: tuple[Shape, ...]

    @property
    def pump_range_m3h(self) -> tuple[float, float]:
        """(lowest, highest) pump output, m³/h."""
        return self.settings["pump_m3h"]

    def setting_range(self, name: str) -> tuple[float, float]:
        """(lowest, highest) value the operator can set for ``pump_m3h``, ``accelerator_pct``
        or ``air_pressure_bar`` on this machine."""
        try:
            return self.settings[name]
        except KeyError:
            raise KeyError(f"robot {self.name!r} has no setting {name!r}; settings: {', '.join(SETTINGS)}") from None

    def joint(self, name: str) -> JointSpec:
        """The joint called ``name``."""
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise KeyError(f"robot {self.name!r} has no joint {name!r}")


def available_robots() -> list[str]:
    """Names of the robot models shipped (each a ``.urdf`` + ``.toml`` pair)."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.toml") if (MODELS_DIR / f"{p.stem}.urdf").exists())


def load_spec(name: str, models_dir: Path = MODELS_DIR) -> RobotSpec:
    """Read and cross-check the robot model ``name`` (``NAME.toml`` + the URDF it names)."""
    sidecar = Path(models_dir) / f"{name}.toml"
    if not sidecar.is_file():
        choices = ", ".join(available_robots()) if Path(models_dir) == MODELS_DIR else "see the folder"
        raise UnknownRobotError(f"unknown robot {name!r}; robots: {choices}")
    try:
        doc = tomllib.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise RobotSpecError(f"{sidecar}: {error}") from None
    return _build(name, sidecar, doc)


# ------------------------------------------------------------------------------------------


def rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """(3, 3) rotation of URDF roll-pitch-yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def urdf_floats(text: str | None, count: int, where: str) -> tuple[float, ...]:
    """``count`` finite numbers from a URDF attribute (zeros when it is absent); RobotSpecError
    naming ``where`` otherwise."""
    if text is None:
        return (0.0,) * count
    try:
        values = tuple(float(x) for x in text.split())
    except ValueError:
        raise RobotSpecError(f"{where}: {text!r} is not {count} numbers") from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise RobotSpecError(f"{where}: {text!r} is not {count} finite numbers")
    return values


def _read_urdf(path: Path) -> tuple[str, list[str], dict[str, dict], list[Shape], list[Shape]]:
    """(base link, link names, movable joints by name, visuals, collisions) of a URDF file."""
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as error:
        raise RobotSpecError(f"{path}: {error}") from None
    materials = {}
    for material in root.findall("material"):
        color = material.find("color")
        if color is not None:
            materials[material.get("name")] = urdf_floats(color.get("rgba"), 4, f"{path}: material")
    links = [link.get("name") for link in root.findall("link")]
    children = set()
    joints: dict[str, dict] = {}
    for joint in root.findall("joint"):
        name, kind = joint.get("name"), joint.get("type")
        child = joint.find("child").get("link")
        children.add(child)
        if kind in ("revolute", "prismatic", "continuous"):
            limit = joint.find("limit")
            if kind == "continuous":
                lower, upper = -math.inf, math.inf
            elif limit is None or limit.get("lower") is None or limit.get("upper") is None:
                raise RobotSpecError(f"{path}: joint {name!r} needs <limit lower=... upper=...>")
            else:
                lower, upper = float(limit.get("lower")), float(limit.get("upper"))
                if not lower < upper:
                    raise RobotSpecError(f"{path}: joint {name!r} has lower >= upper")
            joints[name] = {"kind": kind, "lower": lower, "upper": upper, "child": child}
    roots = [link for link in links if link not in children]
    if len(roots) != 1:
        raise RobotSpecError(f"{path}: expected one root link, found {roots}")
    visuals, collisions = [], []
    for link in root.findall("link"):
        for tag, out in (("visual", visuals), ("collision", collisions)):
            for element in link.findall(tag):
                out.append(_shape(link.get("name"), element, materials, f"{path}: {link.get('name')}",
                                  meshes=tag == "visual"))
    return roots[0], links, joints, visuals, collisions


def _shape(link: str, element, materials: dict, where: str, meshes: bool = False) -> Shape:
    origin = element.find("origin")
    xyz = urdf_floats(origin.get("xyz") if origin is not None else None, 3, where)
    rpy = urdf_floats(origin.get("rpy") if origin is not None else None, 3, where)
    geometry = element.find("geometry")
    if geometry is None or len(geometry) != 1:
        raise RobotSpecError(f"{where}: a shape needs one geometry")
    g = geometry[0]
    mesh = ""
    if g.tag == "mesh" and meshes:
        filename = g.get("filename") or ""
        mesh = builder_name(filename) or ""
        if not mesh:
            raise RobotSpecError(f"{where}: visual mesh {filename!r} is not one of "
                                 f"{', '.join('soe:' + name for name in sorted(BUILDERS))}")
        size = urdf_floats(g.get("scale"), 3, f"{where}: mesh {filename} scale")
        if not all(s > 0 for s in size):
            raise RobotSpecError(f"{where}: mesh {filename} needs a positive scale (its size, m)")
    elif g.tag == "box":
        size = urdf_floats(g.get("size"), 3, where)
    elif g.tag == "cylinder":
        size = (float(g.get("radius")), float(g.get("length")), 0.0)
    elif g.tag == "sphere":
        size = (float(g.get("radius")), 0.0, 0.0)
    else:
        allowed = "box, cylinder, sphere and soe: meshes" if meshes else "box, cylinder and sphere shapes (convex)"
        raise RobotSpecError(f"{where}: only {allowed} are supported, not {g.tag}")
    rgba = (0.6, 0.6, 0.6, 1.0)
    material = element.find("material")
    name = ""
    if material is not None:
        color = material.find("color")
        if color is not None:
            rgba = urdf_floats(color.get("rgba"), 4, where)
        else:
            name = material.get("name") or ""
            if name not in materials:
                raise RobotSpecError(f"{where}: material {name!r} is not defined in the URDF")
            rgba = materials[name]
    return Shape(link, g.tag, size, xyz, rpy, rgba, mesh, name)


def _with_specular(visuals: list[Shape], table, where: str) -> list[Shape]:
    """``visuals`` with the specular strength the sidecar's [materials] gives their material."""
    if not isinstance(table, dict):
        raise RobotSpecError(f"{where}: must be a table of material = specular strength")
    named = {shape.material for shape in visuals}
    unknown = sorted(set(table) - named)
    if unknown:
        raise RobotSpecError(f"{where}: {', '.join(unknown)} is not a material of any visual in the URDF")
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            raise RobotSpecError(f"{where}: {key!r} must be a specular strength from 0 to 1")
    return [replace(shape, specular=float(table.get(shape.material, DEFAULT_SPECULAR))) for shape in visuals]


def _number(table: dict, key: str, where: str, positive: bool = True) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RobotSpecError(f"{where}: {key!r} must be a number")
    if positive and value <= 0:
        raise RobotSpecError(f"{where}: {key!r} must be positive")
    return float(value)


def _vector(table: dict, key: str, where: str, unit: bool = False) -> tuple[float, float, float]:
    value = table.get(key)
    if not isinstance(value, list) or len(value) != 3 or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        raise RobotSpecError(f"{where}: {key!r} must be three numbers")
    vector = tuple(float(v) for v in value)
    if unit:
        norm = math.sqrt(sum(v * v for v in vector))
        if norm == 0:
            raise RobotSpecError(f"{where}: {key!r} must not be zero")
        vector = tuple(v / norm for v in vector)
    return vector


def _table(doc: dict, key: str, where: str) -> dict:
    value = doc.get(key)
    if not isinstance(value, dict):
        raise RobotSpecError(f"{where}: missing table [{key}]")
    return value


def _build(name: str, sidecar: Path, doc: dict) -> RobotSpec:
    where = str(sidecar)
    robot = _table(doc, "robot", where)
    urdf_path = sidecar.parent / str(robot.get("urdf", f"{name}.urdf"))
    if not urdf_path.is_file():
        raise RobotSpecError(f"{where}: URDF {urdf_path.name!r} not found next to it")
    base, links, urdf_joints, visuals, collisions = _read_urdf(urdf_path)

    joints_doc = _table(doc, "joints", where)
    missing = [j for j in urdf_joints if j not in joints_doc]
    extra = [j for j in joints_doc if j not in urdf_joints]
    if missing or extra:
        raise RobotSpecError(
            f"{where}: [joints] must list exactly the URDF's moving joints"
            + (f"; missing {', '.join(missing)}" if missing else "")
            + (f"; not in the URDF: {', '.join(extra)}" if extra else "")
        )
    joints = []
    controls_used = set()
    for joint_name, info in urdf_joints.items():
        table = joints_doc[joint_name]
        jwhere = f"{where}: joints.{joint_name}"
        control = table.get("control")
        if control not in MACHINE_AXES or control in ("drive", "steer"):
            raise RobotSpecError(f"{jwhere}: 'control' must be a boom or nozzle axis of {', '.join(MACHINE_AXES)}")
        if control in controls_used:
            raise RobotSpecError(f"{jwhere}: control {control!r} already drives another joint")
        controls_used.add(control)
        scale = 1.0 if info["kind"] == "prismatic" else math.pi / 180.0
        home = _number(table, "home", jwhere, positive=False) * scale
        if not info["lower"] <= home <= info["upper"]:
            raise RobotSpecError(f"{jwhere}: 'home' is outside the URDF limits")
        joints.append(JointSpec(
            joint_name, info["kind"], control, _number(table, "speed", jwhere) * scale,
            _number(table, "accel", jwhere) * scale, info["lower"], info["upper"], home, info["child"],
        ))

    carrier_doc = _table(doc, "carrier", where)
    cwhere = f"{where}: carrier"
    carrier = CarrierSpec(
        _number(carrier_doc, "max_speed_m_s", cwhere), _number(carrier_doc, "accel_m_s2", cwhere),
        math.radians(_number(carrier_doc, "max_steer_deg", cwhere)),
        math.radians(_number(carrier_doc, "steer_rate_deg_s", cwhere)), _number(carrier_doc, "wheelbase_m", cwhere),
    )

    nozzle_doc = _table(doc, "nozzle", where)
    nwhere = f"{where}: nozzle"
    if nozzle_doc.get("link") not in links:
        raise RobotSpecError(f"{nwhere}: 'link' must name a URDF link, not {nozzle_doc.get('link')!r}")
    nozzle = NozzleSpec(
        nozzle_doc["link"], _vector(nozzle_doc, "origin", nwhere), _vector(nozzle_doc, "axis", nwhere, unit=True),
        math.radians(_number(nozzle_doc, "oscillation_deg", nwhere, positive=False)),
        _number(nozzle_doc, "oscillation_hz", nwhere, positive=False),
    )

    lights = []
    for i, light in enumerate(doc.get("lights", [])):
        lwhere = f"{where}: lights[{i}]"
        if light.get("link") not in links:
            raise RobotSpecError(f"{lwhere}: 'link' must name a URDF link")
        lights.append(LightSpec(
            str(light.get("name", f"light{i}")), light["link"], _vector(light, "origin", lwhere),
            _vector(light, "direction", lwhere, unit=True), _number(light, "cone_deg", lwhere),
            _number(light, "lumen", lwhere),
        ))

    settings_doc = _table(doc, "settings", where)
    settings = {}
    for key in SETTINGS:
        value = settings_doc.get(key)
        if (not isinstance(value, list) or len(value) != 2 or not all(isinstance(v, (int, float)) for v in value)
                or not 0 <= value[0] < value[1]):
            raise RobotSpecError(f"{where}: settings.{key} must be [lowest, highest] with 0 <= lowest < highest")
        settings[key] = (float(value[0]), float(value[1]))

    contact = _table(doc, "contact", where)
    contact_links = tuple(contact.get("links", []))
    unknown = [link for link in contact_links if link not in links]
    if unknown or not contact_links:
        raise RobotSpecError(f"{where}: contact.links must name URDF links" + (f"; unknown: {unknown}" if unknown else ""))
    no_shape = [link for link in contact_links if not any(s.link == link for s in collisions)]
    if no_shape:
        raise RobotSpecError(f"{where}: contact links without a collision shape in the URDF: {', '.join(no_shape)}")

    visuals = _with_specular(visuals, doc.get("materials", {}), f"{where}: materials")

    controls_doc = doc.get("controls", {})
    controls = {device: str(controls_doc[device]) for device in DEVICES if device in controls_doc}
    return RobotSpec(
        name=name, title=str(robot.get("title", name)), description=str(robot.get("description", "")),
        urdf_path=urdf_path, base_link=base, links=tuple(links), joints=tuple(joints), carrier=carrier,
        nozzle=nozzle, lights=tuple(lights), settings=settings, contact_links=contact_links,
        contact_margin_m=_number(contact, "margin_m", f"{where}: contact"),
        warning_m=_number(contact, "warning_m", f"{where}: contact"), controls=controls,
        visuals=tuple(visuals), collisions=tuple(collisions),
    )
