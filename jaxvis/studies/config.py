"""A study's configuration: what a TOML file may say, its defaults, and the models it builds.

A study file has up to five tables and one top-level key, every one optional::

    dtype = "float32"                  # or "float64"

    [robot]
    model = "crs_a465"                 # or "puma560", "ur3e", "ur5e", "ur10e", "ur16e", "panda"
    # or your own arm from its URDF (instead of model; a path relative to this file):
    # urdf = "my_arm.urdf"
    # base_link = "base_link"          # optional: the chain's first and last links
    # tip_link = "tool0"

    [camera]
    model = "xc_hr70"                  # or another jv.cameras.CATALOGUE entry ("realsense_d435_color", ...)
    focal_mm = 3.0                     # the lens (the XC-HR70 ships without one; catalogue C-mount cameras)
    fov_scale = 1.0                    # field-of-view angle multiplier (0.67: 33 % narrower)
    # distortion = "plumb_bob"         # optional: the lens distortion, OpenCV's models and order
    # coeffs = [-0.25, 0.06, 0.0, 0.0, 0.0]
    # or your calibrated camera (instead of model; a path relative to this file):
    # file = "calib.yaml"              # ROS camera_info, OpenCV FileStorage or Kalibr camchain
    # entry = "cam0"                   # optional: which camera of a Kalibr camchain

    [scenarios]                        # options of jv.scenarios.random (see its notes)
    distance_m = [0.32, 0.45]

    [plan]                             # fields of jv.PlanConfig
    border_px = 10.0
    schemes = ["linear"]

    [plan.servo]                       # fields of jv.ServoConfig (the planner's virtual IBVS)
    steps = 500
    gain = 0.5

    [plan.roadmap]                     # fields of jv.RoadmapConfig (where the paper's method gives up)
    nodes = 96
    roadmap = true                     # false (and branch_waypoints = false): the paper's method alone

    [scene]                            # optional: a workcell per task (jaxvis.studies.clutter)
    table = "under_target"
    obstacles = 4                      # random boxes around each task's target

``resolve`` fills in every default, so the resolved dictionary (kept in a study's manifest,
hashed to recognise the study) says everything that decides the results. Errors name the key
(``plan.boder_px``) and the problem; they are ``ConfigError`` (a ``ValueError``), which the
command line turns into exit status 2.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys

from jaxvis.planning.ibvs.law import ServoConfig
from jaxvis.planning.problem import PlanConfig, RoadmapConfig
from jaxvis.vision.calibration import CalibrationError
from jaxvis.vision.camera import check_distortion
from jaxvis.vision.cameras import CATALOGUE, XC_HR70_DEFAULT_FOCAL_MM

#: Plan fields a sweep may vary without recompiling (traced numbers; ``servo.*`` are the
#: ``ServoConfig``'s), and the camera's.
TRACED_PLAN = ("border_px", "fps", "blend", "servo.gain", "servo.dt", "servo.damping_max", "servo.damping_eps",
               "servo.tolerance_px", "servo.stall_px", "servo.limit_gain", "roadmap.seed", "roadmap.spread", "roadmap.distance_spread")
#: Shape settings a sweep may vary too: every value compiles its own planner (once).
STATIC_PLAN = ("roadmap.nodes", "roadmap.neighbors", "roadmap.edge_samples")
#: Lens-distortion coefficients a sweep may vary (traced too: one planner for every value; a
#: pinhole camera becomes ``plumb_bob``, see ``Camera.with_coefficient``).
COEFFICIENTS = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
SWEEPABLE = TRACED_PLAN + STATIC_PLAN + ("fov_scale", "focal_mm") + COEFFICIENTS
#: ``[plan]`` keys of earlier versions, now in ``[plan.servo]`` (named in the error message).
MOVED_TO_SERVO = {"servo_gain": "gain", "servo_dt": "dt", "damping_max": "damping_max", "damping_eps": "damping_eps",
                  "tolerance_px": "tolerance_px", "servo_steps": "steps", "servo_depth": "depth"}

ROBOTS = ("crs_a465", "puma560", "ur3e", "ur5e", "ur10e", "ur16e", "panda")
#: ``[robot]`` keys of an arm given by its URDF file (instead of ``model``).
URDF_KEYS = ("urdf", "base_link", "tip_link")
CAMERAS = tuple(CATALOGUE)
#: ``[camera]`` keys of a catalogue camera, and of a calibrated one given by its file.
CAMERA_KEYS = ("model", "focal_mm", "fov_scale", "distortion", "coeffs")
CAMERA_FILE_KEYS = ("file", "entry", "fov_scale")


class ConfigError(ValueError):
    """A study configuration that cannot be used; the message names the key."""


def _fields(obj) -> dict:
    """A config dataclass as a TOML-like dict (tuples as lists, nested configs as tables)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = _fields(v) if dataclasses.is_dataclass(v) else (list(v) if isinstance(v, tuple) else v)
    return out


def _plan_defaults() -> dict:
    return _fields(PlanConfig())


def plan_config(plan: dict) -> PlanConfig:
    """The ``PlanConfig`` of a resolved ``[plan]`` table."""
    return PlanConfig(**{**plan, "schemes": tuple(plan["schemes"]), "servo": ServoConfig(**plan["servo"]),
                         "roadmap": RoadmapConfig(**plan["roadmap"])})


def with_value(cfg: PlanConfig, param: str, value) -> PlanConfig:
    """``cfg`` with the field ``param`` (``TRACED_PLAN``, ``STATIC_PLAN``; ``servo.gain``...) set
    to ``value`` (an int for a static one)."""
    head, _, rest = param.partition(".")
    if rest:
        inner = getattr(cfg, head)
        if param in STATIC_PLAN:
            if float(value) != int(value):
                raise ConfigError(f"sweep: {param} takes whole numbers, got {value!r}")
            value = int(value)
        return dataclasses.replace(cfg, **{head: dataclasses.replace(inner, **{rest: value})})
    return dataclasses.replace(cfg, **{param: value})


def defaults() -> dict:
    """The resolved configuration of a study file that says nothing."""
    from jaxvis.studies.scenarios import DEFAULTS

    return {
        "dtype": "float32",
        "robot": {"model": "crs_a465"},
        "camera": {"model": "xc_hr70", "focal_mm": XC_HR70_DEFAULT_FOCAL_MM, "fov_scale": 1.0},
        "scenarios": {k: (list(v) if isinstance(v, tuple) else v) for k, v in DEFAULTS.items()},
        "plan": _plan_defaults(),
    }


def _kind(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "list"
    return type(v).__name__


def _check_value(key: str, default, value):
    """``value`` of the same kind as ``default`` (numbers as float unless the default is an int)."""
    if isinstance(default, bool) or isinstance(value, bool):
        if not isinstance(value, bool) or not isinstance(default, bool):
            raise ConfigError(f"config: {key} must be a {_kind(default)}, got {value!r}")
        return value
    if isinstance(default, (int, float)):
        if not isinstance(value, (int, float)):
            raise ConfigError(f"config: {key} must be a number, got {value!r}")
        if isinstance(default, int) and not isinstance(value, int):
            raise ConfigError(f"config: {key} must be an integer, got {value!r}")
        if isinstance(value, float) and math.isinf(value):
            raise ConfigError(f"config: {key} must be finite, got {value!r}")
        return value if isinstance(default, int) else float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"config: {key} must be a string, got {value!r}")
        return value
    if isinstance(default, list):
        if isinstance(value, (int, float)) and not isinstance(value, bool) and all(
            isinstance(d, (int, float)) for d in default
        ):
            return float(value)  # a (lo, hi) range given as one number
        if not isinstance(value, list):
            raise ConfigError(f"config: {key} must be a list, got {value!r}")
        return list(value)
    raise ConfigError(f"config: {key}: unsupported value {value!r}")


def resolve(user: dict | None, base_dir=None) -> dict:
    """Defaults overlaid with ``user`` (a parsed TOML document or a dict); checks every key.
    ``base_dir``: where a relative ``robot.urdf`` path starts (the study file's folder; default
    the working directory)."""
    out = defaults()
    user = {} if user is None else user
    if not isinstance(user, dict):
        raise ConfigError(f"config: expected a table of settings, got {type(user).__name__}")
    for section, body in user.items():
        if section == "scene":  # only where the file has one: studies without it keep their digest
            if not isinstance(body, dict):
                raise ConfigError(f"config: [scene] must be a table, got {body!r}")
            from jaxvis.studies.clutter import check_options as check_scene

            try:
                out["scene"] = check_scene(body)
            except ValueError as e:
                raise ConfigError(f"config: scene.{e}") from None
            continue
        if section not in out:
            raise ConfigError(f"config: unknown key {section!r}; known: {sorted(out) + ['scene']}")
        if section == "dtype":
            if body not in ("float32", "float64"):
                raise ConfigError(f"config: dtype must be 'float32' or 'float64', got {body!r}")
            out["dtype"] = body
            continue
        if not isinstance(body, dict):
            raise ConfigError(f"config: [{section}] must be a table, got {body!r}")
        if section == "robot" and any(k in body for k in URDF_KEYS):
            out["robot"] = _urdf_robot(body, base_dir)
            continue
        if section == "camera":
            out["camera"] = _camera_table(body, base_dir)
            continue
        _overlay(section, out[section], body)
    if "urdf" not in out["robot"] and out["robot"]["model"] not in ROBOTS:
        raise ConfigError(f"config: robot.model must be one of {ROBOTS}, got {out['robot']['model']!r}")
    _check_models(out)
    return out


def _focal_default(model: str):
    """The catalogue camera's default lens (mm), or None if it has a fixed one."""
    import inspect

    p = inspect.signature(CATALOGUE[model]).parameters.get("focal_mm")
    return None if p is None else float(p.default)


def _camera_table(body: dict, base_dir) -> dict:
    """The resolved ``[camera]``: a catalogue model (its lens, an optional distortion), or a
    calibration file (absolute path and SHA-256: an edited file is another camera). Host-only:
    the file is parsed here, so a bad one fails before any work."""
    import os

    known = CAMERA_KEYS + CAMERA_FILE_KEYS + ("file_sha256",)
    for key in body:
        if key not in known:
            raise ConfigError(f"config: unknown key 'camera.{key}'; known in [camera]: {sorted(set(known) - {'file_sha256'})}")
    fov_scale = _check_value("camera.fov_scale", 1.0, body.get("fov_scale", 1.0))
    if "file" in body:
        for key in body:
            if key not in CAMERA_FILE_KEYS + ("file_sha256",):
                raise ConfigError(f"config: camera.{key} cannot be given beside camera.file (the calibration file "
                                  "holds the intrinsics and the lens distortion)")
        for key in ("file", "entry"):
            if key in body and not (isinstance(body[key], str) and body[key]):
                raise ConfigError(f"config: camera.{key} must be a non-empty string, got {body[key]!r}")
        path = os.path.abspath(os.path.join(os.fspath(base_dir or os.getcwd()), os.path.expanduser(body["file"])))
        _, sha256 = _read_file("camera.file", path, body.get("file_sha256"), "camera")
        c = _read_calibration(path, body.get("entry"))
        out = {"file": path, "file_sha256": sha256, "fov_scale": fov_scale}
        out.update({"entry": body["entry"]} if "entry" in body else {})
        _check_fov(fov_scale, math.degrees(math.atan(c["width"] / (2 * c["fx"]))))
        return out
    model = _check_value("camera.model", "xc_hr70", body.get("model", "xc_hr70"))
    if model not in CAMERAS:
        raise ConfigError(f"config: camera.model must be one of {CAMERAS}, got {model!r}")
    out = {"model": model}
    focal = _focal_default(model)
    if focal is None and "focal_mm" in body:
        raise ConfigError(f"config: camera.focal_mm: the {model} has a fixed lens (only "
                          f"{[m for m in CAMERAS if _focal_default(m) is not None]} take one)")
    if focal is not None:
        out["focal_mm"] = _check_value("camera.focal_mm", focal, body.get("focal_mm", focal))
        if not out["focal_mm"] > 0:
            raise ConfigError(f"config: camera.focal_mm must be > 0, got {out['focal_mm']!r}")
    out["fov_scale"] = fov_scale
    if "distortion" in body or "coeffs" in body:
        if "distortion" not in body:
            raise ConfigError("config: camera.coeffs needs camera.distortion (the model they are coefficients of)")
        dist = _check_value("camera.distortion", "none", body["distortion"])
        coeffs = body.get("coeffs", [])
        if not isinstance(coeffs, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                   for v in coeffs):
            raise ConfigError(f"config: camera.coeffs must be a list of numbers, got {coeffs!r}")
        try:
            out["distortion"], out["coeffs"] = dist, list(check_distortion(dist, coeffs))
        except ValueError as e:
            raise ConfigError(f"config: {e}") from None
    if model.startswith("xc_hr70"):  # the sensor is known without building the camera
        _check_fov(fov_scale, _half_fov_deg(out["focal_mm"]))
    elif not fov_scale > 0:
        _check_fov(fov_scale, 1.0)
    return out


def _check_fov(fov_scale: float, half_fov_deg: float) -> None:
    if not (fov_scale > 0 and fov_scale * half_fov_deg < 90):
        raise ConfigError(f"config: camera.fov_scale must be > 0 (and keep the field of view below 180 deg), "
                          f"got {fov_scale!r}")


def _read_calibration(path: str, entry):
    from jaxvis.vision import calibration

    try:
        return calibration.read(path, camera=entry)
    except CalibrationError as e:
        raise ConfigError(f"config: camera.file: {e}") from None


def _urdf_robot(body: dict, base_dir) -> dict:
    """The resolved ``[robot]`` of an arm given by a URDF file: its absolute path, the chain's
    links, and the SHA-256 of the file's bytes (part of the study's identity: an edited file is a
    different arm). The file is parsed here (pure Python), so a bad one fails before any work."""
    import os

    from jaxvis.kinematics import urdf

    for key in body:
        if key not in URDF_KEYS + ("urdf_sha256",):  # the hash: a resolved configuration again
            hint = " (give robot.model or robot.urdf, not both)" if key == "model" else ""
            raise ConfigError(f"config: unknown key 'robot.{key}' beside robot.urdf{hint}; known: {list(URDF_KEYS)}")
    for key in URDF_KEYS:
        if key in body and not (isinstance(body[key], str) and body[key]):
            raise ConfigError(f"config: robot.{key} must be a non-empty string, got {body[key]!r}")
    if "urdf" not in body:
        raise ConfigError("config: robot.base_link / robot.tip_link need robot.urdf (the file they name links of)")
    path = os.path.abspath(os.path.join(os.fspath(base_dir or os.getcwd()), os.path.expanduser(body["urdf"])))
    data, sha256 = _read_file("robot.urdf", path, body.get("urdf_sha256"), "arm")  # a hash: a resolved configuration again
    try:
        urdf.read_chain(data.decode("utf-8", errors="replace"), body.get("base_link"), body.get("tip_link"))
    except ValueError as e:
        raise ConfigError(f"config: robot.urdf ({path}): {e}") from None
    out = {"urdf": path, "urdf_sha256": sha256}
    out.update({k: body[k] for k in ("base_link", "tip_link") if k in body})
    return out


def _read_file(key: str, path: str, sha256: str | None, what: str) -> tuple:
    """``(bytes, SHA-256 hex)`` of the file at ``path`` (``key``: ``robot.urdf``, ``camera.file``);
    ``ConfigError`` if it cannot be read, or if ``sha256`` is given and the file no longer has it
    (another arm or camera than the study's)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ConfigError(f"config: {key}: cannot read {path}: {e.strerror or e}") from None
    digest = hashlib.sha256(data).hexdigest()
    if sha256 is not None and digest != sha256:
        raise ConfigError(f"config: {key}: {path} changed since the study was configured "
                          f"(its SHA-256 differs): a different {what}; start a new study for it")
    return data, digest


def _overlay(where: str, out: dict, body: dict) -> None:
    """Check and copy ``body``'s keys into the defaults ``out`` (nested tables recursively)."""
    for key, value in body.items():
        if key not in out:
            hint = ""
            if where == "plan" and key in MOVED_TO_SERVO:
                hint = f" (it moved: write [plan.servo] {MOVED_TO_SERVO[key]} = ...)"
            raise ConfigError(f"config: unknown key '{where}.{key}'{hint}; known in [{where}]: {sorted(out)}")
        if isinstance(out[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"config: [{where}.{key}] must be a table, got {value!r}")
            _overlay(f"{where}.{key}", out[key], value)
        else:
            out[key] = _check_value(f"{where}.{key}", out[key], value)


def _check_models(resolved: dict) -> None:
    """The plan and scenario settings' own validation, naming the table (pure Python: no JAX
    computation, so the command line can still choose the devices afterwards)."""
    from jaxvis.studies.scenarios import check_options

    try:
        plan_config(resolved["plan"])
    except (TypeError, ValueError) as e:
        raise ConfigError(f"config: [plan] {e}") from None
    try:
        check_options({k: (tuple(v) if isinstance(v, list) else v) for k, v in resolved["scenarios"].items()})
    except ValueError as e:
        raise ConfigError(f"config: [scenarios] {e}") from None


def _half_fov_deg(focal_mm: float) -> float:
    from jaxvis.vision.cameras import XC_HR70_PIXEL_MM, XC_HR70_SIZE_PX

    width_mm = XC_HR70_SIZE_PX[0] * XC_HR70_PIXEL_MM
    return math.degrees(math.atan(width_mm / 2 / focal_mm))


def load(path) -> dict:
    """Read and resolve a TOML study file (``ConfigError`` for a bad file or key)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"config: no such file: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config: {path} is not valid TOML: {e}") from None
    import os

    return resolve(doc, base_dir=os.path.dirname(os.path.abspath(os.fspath(path))))


def digest(obj) -> str:
    """SHA-256 of the canonical JSON of ``obj`` (sorted keys): a study's identity."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


@dataclasses.dataclass(frozen=True)
class Models:
    """What a resolved configuration builds."""

    robot: object
    camera: object
    scenario_options: dict
    plan: PlanConfig
    dtype: str
    scene: dict | None = None  # the [scene] table (studies.clutter), None: no workcell


def build(resolved: dict) -> Models:
    """The robot, camera, scenario options and ``PlanConfig`` of a resolved configuration."""
    import jax
    import jax.numpy as jnp

    if resolved["dtype"] == "float64" and not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)
    dt = jnp.dtype(resolved["dtype"])
    robot = _build_robot(resolved["robot"], dt)
    cam = camera(resolved)
    _check_models(resolved)
    plan = plan_config(resolved["plan"])
    opts = {k: (tuple(v) if isinstance(v, list) else v) for k, v in resolved["scenarios"].items()}
    return Models(robot, cam, opts, plan, resolved["dtype"], resolved.get("scene"))


def _build_robot(spec: dict, dtype):
    """The catalogue arm ``spec["model"]``, or the URDF arm, checked against the file's hash."""
    from jaxvis.kinematics import robots
    from jaxvis.kinematics.ik import NumericIK, ik_solver, prefer_closed_form
    from jaxvis.kinematics.robot import Robot

    if "urdf" not in spec:
        return getattr(robots, spec["model"])(dtype=dtype)
    data, _ = _read_file("robot.urdf", spec["urdf"], spec["urdf_sha256"], "arm")
    # a URDF of a spherical-wrist or Universal Robots arm is solved in closed form (as DH)
    robot = prefer_closed_form(Robot.from_urdf(data.decode("utf-8", errors="replace"), spec.get("base_link"),
                                               spec.get("tip_link"), dtype=dtype))
    if ik_solver(robot) == "numeric" and robot.numeric_ik is None:
        # any other arm: the numeric IK from its start table (built once, the same every time)
        robot = dataclasses.replace(robot, numeric_ik=NumericIK.for_robot(robot))
    return robot


def camera(resolved: dict, focal_mm: float | None = None, fov_scale: float | None = None,
           coefficient: tuple | None = None):
    """The configured camera, optionally with another lens, field-of-view scale or one
    distortion coefficient (``("k1", -0.2)``): the same pytree structure for every value of a
    sweep, so sweeping them reuses the compiled planner."""
    import jax.numpy as jnp

    from jaxvis.vision.camera import Camera

    c = resolved["camera"]
    dt = jnp.dtype(resolved["dtype"])
    if "file" in c:
        if focal_mm is not None:
            raise ConfigError("sweep: focal_mm needs a catalogue camera; camera.file fixes the lens")
        _read_file("camera.file", c["file"], c["file_sha256"], "camera")
        _read_calibration(c["file"], c.get("entry"))  # a bad file: ConfigError, naming the field
        cam = Camera.from_file(c["file"], camera=c.get("entry"), dtype=dt)
    else:
        kw = {"dtype": dt}
        if "focal_mm" in c:
            kw["focal_mm"] = c["focal_mm"] if focal_mm is None else focal_mm
        elif focal_mm is not None:
            raise ConfigError(f"sweep: focal_mm: the {c['model']} has a fixed lens")
        cam = CATALOGUE[c["model"]](**kw)
        if "distortion" in c:
            cam = cam.with_distortion(c["distortion"], c["coeffs"])
    if coefficient is not None:
        try:
            cam = cam.with_coefficient(*coefficient)
        except ValueError as e:
            raise ConfigError(f"sweep: {e}") from None
    scale = c["fov_scale"] if fov_scale is None else fov_scale
    _check_fov(scale, math.degrees(math.atan(float(cam.width) / (2 * float(cam.fx)))))
    return cam.with_fov_scale(scale)
