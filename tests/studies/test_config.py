"""Study configurations (``studies.config``): defaults, errors that name the key, a URDF arm,
the CLI's exit code 2 without a traceback."""

from __future__ import annotations

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxvis as jv
from jaxvis.cli.main import main
from jaxvis.studies import config as studyconfig


def test_config_defaults_and_named_errors(tmp_path):
    r = studyconfig.resolve({"plan": {"border_px": 5}, "scenarios": {"distance_m": [0.3, 0.4]}})
    assert r["plan"]["border_px"] == 5.0 and r["scenarios"]["distance_m"] == [0.3, 0.4]
    assert r["camera"] == {"model": "xc_hr70", "focal_mm": 3.0, "fov_scale": 1.0}
    assert studyconfig.digest(r) == studyconfig.digest(studyconfig.resolve(json.loads(json.dumps(r))))
    with pytest.raises(studyconfig.ConfigError, match=r"unknown key 'plan\.boder_px'"):
        studyconfig.resolve({"plan": {"boder_px": 5}})
    with pytest.raises(studyconfig.ConfigError, match=r"unknown key 'planner'"):
        studyconfig.resolve({"planner": {}})
    with pytest.raises(studyconfig.ConfigError, match=r"plan\.border_px must be a number, got 'ten'"):
        studyconfig.resolve({"plan": {"border_px": "ten"}})
    with pytest.raises(studyconfig.ConfigError, match=r"plan\.servo\.steps must be an integer"):
        studyconfig.resolve({"plan": {"servo": {"steps": 2.5}}})
    # a key of earlier versions: the message says where it moved
    with pytest.raises(studyconfig.ConfigError, match=r"plan\.servo_steps.*moved: write \[plan\.servo\] steps"):
        studyconfig.resolve({"plan": {"servo_steps": 300}})
    with pytest.raises(studyconfig.ConfigError, match=r"\[plan\.servo\] must be a table"):
        studyconfig.resolve({"plan": {"servo": 3}})
    with pytest.raises(studyconfig.ConfigError, match=r"\[plan\] PlanConfig.schemes: unknown scheme 'spline'"):
        studyconfig.resolve({"plan": {"schemes": ["spline"]}})
    with pytest.raises(studyconfig.ConfigError, match=r"\[scenarios\].*distance_m"):
        studyconfig.resolve({"scenarios": {"distance_m": [0.5, 0.3]}})
    with pytest.raises(studyconfig.ConfigError, match=r"robot\.model must be one of"):
        studyconfig.resolve({"robot": {"model": "ur5"}})
    bad = tmp_path / "bad.toml"
    bad.write_text("[plan\nborder_px = 1\n")
    with pytest.raises(studyconfig.ConfigError, match="not valid TOML"):
        studyconfig.load(bad)


def test_config_takes_a_urdf_arm(tmp_path):
    """``[robot] urdf = ...``: resolved to an absolute path (relative to the study file) and the
    file's hash, parsed at once (a bad file fails by name before any work), rebuilt by ``build``,
    and refused once the file changes (a different arm)."""
    src = (pathlib.Path(__file__).resolve().parents[1] / "data" / "panda.urdf").read_text()
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "mine.urdf").write_text(src)
    toml = tmp_path / "study.toml"
    toml.write_text('[robot]\nurdf = "arms/mine.urdf"\ntip_link = "flange"\n')
    r = studyconfig.load(toml)
    assert r["robot"]["urdf"] == str(tmp_path / "arms" / "mine.urdf") and r["robot"]["tip_link"] == "flange"
    assert len(r["robot"]["urdf_sha256"]) == 64 and "model" not in r["robot"]
    assert studyconfig.digest(studyconfig.resolve(json.loads(json.dumps(r)))) == studyconfig.digest(r)  # idempotent
    robot = studyconfig.build(r).robot
    assert robot.n == 7 and robot.convention == "modified" and jv.ik_solver(robot) == "free_q7"  # prefer_closed_form
    np.testing.assert_allclose(np.asarray(jv.fk(robot, np.zeros(7)), float),
                               np.asarray(jv.fk(jv.Robot.from_urdf(tmp_path / "arms" / "mine.urdf"), np.zeros(7))),
                               atol=1e-6)
    assert studyconfig.resolve({"robot": {"model": "panda"}})["robot"] == {"model": "panda"}
    with pytest.raises(studyconfig.ConfigError, match=r"robot\.model.*not both"):
        studyconfig.resolve({"robot": {"model": "ur5e", "urdf": "x.urdf"}})
    with pytest.raises(studyconfig.ConfigError, match=r"robot\.tip_link need robot\.urdf"):
        studyconfig.resolve({"robot": {"tip_link": "tool0"}})
    with pytest.raises(studyconfig.ConfigError, match=r"robot\.urdf: cannot read .*nowhere\.urdf"):
        studyconfig.resolve({"robot": {"urdf": "nowhere.urdf"}}, base_dir=tmp_path)
    with pytest.raises(studyconfig.ConfigError, match=r"robot\.urdf .*tip_link: no <link name='link9'>"):
        studyconfig.resolve({"robot": {"urdf": "arms/mine.urdf", "tip_link": "link9"}}, base_dir=tmp_path)
    (tmp_path / "arms" / "mine.urdf").write_text(src.replace('velocity="2.175"', 'velocity="2.0"', 1))
    with pytest.raises(studyconfig.ConfigError, match=r"changed since the study was configured"):
        studyconfig.build(r)
    with pytest.raises(studyconfig.ConfigError, match=r"changed since the study was configured"):
        studyconfig.resolve(r)


@pytest.mark.slow
def test_config_gives_a_urdf_arm_without_a_closed_form_the_tabled_numeric_ik(tmp_path):
    """A URDF arm no closed form solves (the UR5e with its wrist's fifth axis tilted) gets the
    numeric IK with a start table for itself, the same table on every build."""
    src = (pathlib.Path(__file__).resolve().parents[1] / "data" / "ur5e.urdf").read_text()
    bent = src.replace('<origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>',
                       '<origin xyz="0 0 0.0997" rpy="-1.3 0 0"/>')
    assert bent != src
    (tmp_path / "bent.urdf").write_text(bent)
    (tmp_path / "study.toml").write_text('[robot]\nurdf = "bent.urdf"\n')
    r = studyconfig.load(tmp_path / "study.toml")
    robot = studyconfig.build(r).robot
    assert jv.ik_solver(robot) == "numeric" and robot.numeric_ik.seed_table is not None
    assert robot.numeric_ik == studyconfig.build(r).robot.numeric_ik
    T = np.asarray(jv.fk(robot, np.full(6, 0.4)))
    sol = jax.jit(jv.ik)(robot, jnp.asarray(T))
    d = np.abs(np.angle(np.exp(1j * (np.asarray(sol.q) - 0.4)))).max(-1)
    assert (d[np.asarray(sol.valid)] < 1e-3).any()


def test_cli_config_error_exits_2_without_traceback(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[plan]\nboder_px = 3\n")
    assert main(["study", "--config", str(cfg), "--out", str(tmp_path / "s"), "--n", "10"]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'plan.boder_px'" in err and "Traceback" not in err
    assert main(["sweep", "--param", "bogus", "--values", "1,2", "--out", str(tmp_path / "w"), "--n", "10"]) == 2
    assert "cannot sweep 'bogus'" in capsys.readouterr().err
    assert main(["sweep", "--param", "border_px", "--values", "1:2", "--out", str(tmp_path / "w")]) == 2
    assert "start:stop:count" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()  # refused before anything was written


def test_config_camera_table_catalogue_distortion_and_errors(tmp_path):
    """``[camera]``: a catalogue model (a fixed lens takes no focal_mm), an optional distortion
    checked by name, errors naming the key; the pinhole default resolves as before."""
    r = studyconfig.resolve({"camera": {"model": "realsense_d435_color"}})
    assert r["camera"] == {"model": "realsense_d435_color", "fov_scale": 1.0}
    cam = studyconfig.build(r).camera
    assert cam.name.startswith("Intel RealSense D435") and float(cam.width) == 1920.0
    r = studyconfig.resolve({"camera": {"model": "blackfly_s_imx252_4mm"}})
    assert r["camera"]["focal_mm"] == 4.0  # that camera's own default lens
    r = studyconfig.resolve({"camera": {"distortion": "plumb_bob", "coeffs": [-0.25, 0.06, 0, 0, 0]}})
    assert r["camera"] == {"model": "xc_hr70", "focal_mm": 3.0, "fov_scale": 1.0, "distortion": "plumb_bob",
                           "coeffs": [-0.25, 0.06, 0.0, 0.0, 0.0]}
    cam = studyconfig.build(r).camera
    assert cam.distortion == "plumb_bob" and float(cam.coeffs[0]) == pytest.approx(-0.25)
    assert studyconfig.digest(studyconfig.resolve(json.loads(json.dumps(r)))) == studyconfig.digest(r)
    cases = [
        ({"model": "d435"}, r"camera\.model must be one of \('xc_hr70',"),
        ({"model": "realsense_d405", "focal_mm": 2.0}, r"camera\.focal_mm: the realsense_d405 has a fixed lens"),
        ({"coeffs": [0.1]}, r"camera\.coeffs needs camera\.distortion"),
        ({"distortion": "fisheye"}, r"camera\.distortion: must be one of"),
        ({"distortion": "equidistant", "coeffs": [0.1, 0.2]}, r"camera\.coeffs: equidistant takes 4"),
        ({"distortion": "plumb_bob", "coeffs": "k1"}, r"camera\.coeffs must be a list of numbers"),
        ({"focal_mm": -3.0}, r"camera\.focal_mm must be > 0"),
        ({"fov_scale": 3.0}, r"camera\.fov_scale must be > 0 \(and keep the field of view below 180 deg\)"),
        ({"lens": "3mm"}, r"unknown key 'camera\.lens'"),
    ]
    for body, match in cases:
        with pytest.raises(studyconfig.ConfigError, match=match):
            studyconfig.resolve({"camera": body})


def test_config_takes_a_calibration_file(tmp_path):
    """``[camera] file = ...``: the absolute path and the file's hash, parsed at once (a bad file
    fails by name), rebuilt by ``build`` with the file's lens, refused once the file changes."""
    src = (pathlib.Path(__file__).resolve().parents[1] / "data" / "camera_info_ros.yaml").read_text()
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "mine.yaml").write_text(src)
    toml = tmp_path / "study.toml"
    toml.write_text('[camera]\nfile = "cal/mine.yaml"\n')
    r = studyconfig.load(toml)
    assert r["camera"]["file"] == str(tmp_path / "cal" / "mine.yaml") and len(r["camera"]["file_sha256"]) == 64
    assert studyconfig.digest(studyconfig.resolve(json.loads(json.dumps(r)))) == studyconfig.digest(r)
    cam = studyconfig.build(r).camera
    ref = jv.Camera.from_file(tmp_path / "cal" / "mine.yaml")
    assert cam.distortion == ref.distortion
    np.testing.assert_allclose(np.asarray(cam.coeffs), np.asarray(ref.coeffs, np.float32))
    np.testing.assert_allclose(float(cam.fx), float(ref.fx), rtol=1e-6)
    with pytest.raises(studyconfig.ConfigError, match=r"camera\.focal_mm cannot be given beside camera\.file"):
        studyconfig.resolve({"camera": {"file": "cal/mine.yaml", "focal_mm": 3.0}}, base_dir=tmp_path)
    with pytest.raises(studyconfig.ConfigError, match=r"camera\.file: cannot read .*nowhere\.yaml"):
        studyconfig.resolve({"camera": {"file": "nowhere.yaml"}}, base_dir=tmp_path)
    (tmp_path / "cal" / "bad.yaml").write_text(src.replace("camera_matrix:", "camera_matrx:"))
    with pytest.raises(studyconfig.ConfigError, match=r"camera\.file: .*bad\.yaml: .*camera_matrix"):
        studyconfig.resolve({"camera": {"file": "cal/bad.yaml"}}, base_dir=tmp_path)
    (tmp_path / "cal" / "mine.yaml").write_text(src.replace("camera_name:", "camera_name: x\n#", 1))
    with pytest.raises(studyconfig.ConfigError, match=r"camera\.file: .*changed since the study was configured"):
        studyconfig.build(r)


def test_config_distortion_coefficients_are_sweepable():
    from jaxvis.studies.runner import Sweep, _variant

    r = studyconfig.resolve({})
    models = studyconfig.build(r)
    sw = Sweep("k1", (-0.2, 0.0, 0.1))
    cams = [_variant(models, r, sw, j)[0] for j in range(3)]
    assert all(c.distortion == "plumb_bob" for c in cams)
    assert [float(c.coeffs[0]) for c in cams] == pytest.approx([-0.2, 0.0, 0.1])
    import jax

    assert len({jax.tree_util.tree_structure(c) for c in cams}) == 1  # one compiled planner for all
    with pytest.raises(studyconfig.ConfigError, match=r"sweep: cannot sweep 'k7'"):
        Sweep("k7", (0.1,))
