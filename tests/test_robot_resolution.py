"""``--robot``: an MJCF file or ``menagerie:NAME``, resolved without downloading; every
bad value is one ModelError line (exit 2 on the command line)."""

from __future__ import annotations

import os
import sys

import pytest
from arms import seven_joint_xml, write

from irp6_mj.cli import main
from irp6_mj.errors import ModelError
from irp6_mj.model.robot import resolve_robot


@pytest.fixture
def mm():
    """The mujoco-menagerie package (the dev extra installs it)."""
    return pytest.importorskip("mujoco_menagerie")


@pytest.fixture
def offline(monkeypatch, tmp_path):
    """No checkout, an empty cache, and a base URL that cannot be reached (nothing downloads)."""
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    monkeypatch.setenv("MENAGERIE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MENAGERIE_BASE_URL", (tmp_path / "no-such-server").as_uri())
    return tmp_path


def test_an_mjcf_file_resolves_to_its_absolute_path(tmp_path, monkeypatch):
    """A relative path to an MJCF file comes back absolute, unchanged otherwise."""
    write(tmp_path, "arm.xml", seven_joint_xml())
    monkeypatch.chdir(tmp_path)
    assert resolve_robot("arm.xml") == tmp_path / "arm.xml"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing.xml", "not found"),
        (lambda d: d, "is a folder"),
        (lambda d: (os.mkfifo(d / "pipe.xml"), d / "pipe.xml")[1], "is not a regular file"),
        (lambda d: write(d, "notes.txt", "hello [robot]"), "is not an XML file"),
        (lambda d: write(d, "arm.urdf", "<robot name='r'><link name='a'/></robot>"), "has the XML root <robot>"),
    ],
)
def test_bad_paths_are_one_line_errors(tmp_path, make, message):
    """Missing files, folders, FIFOs (never opened), non-XML and non-MJCF files are refused."""
    path = make(tmp_path)
    with pytest.raises(ModelError, match=message) as err:
        resolve_robot(str(path))
    assert "\n" not in str(err.value) and "expected an MJCF file" in str(err.value)


def _checkout(root, name="franka_emika_panda", entry="scene.xml"):
    (root / name).mkdir(parents=True)
    return write(root / name, entry, seven_joint_xml())


def test_menagerie_from_a_checkout(mm, offline, monkeypatch):
    """MENAGERIE_ROOT names a checkout: NAME is its folder, the entry the robot's default scene."""
    path = _checkout(offline / "menagerie")
    monkeypatch.setenv("MENAGERIE_ROOT", str(offline / "menagerie"))
    assert resolve_robot("menagerie:franka_emika_panda") == path
    panda = write(path.parent, "panda.xml", seven_joint_xml())
    assert resolve_robot("menagerie:franka_emika_panda/panda") == panda
    with pytest.raises(ModelError, match="not found in the checkout"):
        resolve_robot("menagerie:universal_robots_ur5e")


def test_menagerie_from_the_cache(mm, offline):
    """A robot the package's cache holds (published with its .complete marker) resolves offline."""
    robot = mm.get("universal_robots_ur5e")
    folder = mm.Cache().model_path(robot)
    folder.mkdir(parents=True)
    (folder / ".complete").write_text("{}")
    path = write(folder, "scene.xml", seven_joint_xml())
    assert resolve_robot("menagerie:universal_robots_ur5e") == path


def test_menagerie_neither_cached_nor_checked_out(mm, offline):
    """Without cache or checkout: one line naming both ways to get the robot; no download."""
    with pytest.raises(ModelError, match="not in the Menagerie cache .* prefetch franka_emika_panda") as err:
        resolve_robot("menagerie:franka_emika_panda")
    assert "\n" not in str(err.value)
    assert not (offline / "cache" / "models").exists()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("menagerie:franka_panda", "Did you mean 'franka_emika_panda'"),
        ("menagerie:zzzzzz", r"Unknown robot 'zzzzzz'; expected a Menagerie robot name \(`mujoco-menagerie names`"),
        ("menagerie:franka_emika_panda/nope", "has no entry point 'nope'"),
        ("menagerie:", "malformed"),
        ("menagerie:a/b/c", "malformed"),
    ],
)
def test_menagerie_unknown_names(mm, offline, value, message):
    """Unknown robots (with the package's near match), unknown entries and malformed values."""
    with pytest.raises(ModelError, match=message):
        resolve_robot(value)


def test_menagerie_without_the_package(offline, monkeypatch):
    """Without mujoco-menagerie: one line naming the extra, unless MENAGERIE_ROOT names a checkout."""
    monkeypatch.setitem(sys.modules, "mujoco_menagerie", None)  # import fails
    with pytest.raises(ModelError, match=r'needs the mujoco-menagerie package \(pip install "irp6-mj\[menagerie\]"\)'):
        resolve_robot("menagerie:franka_emika_panda")
    path = _checkout(offline / "checkout")
    monkeypatch.setenv("MENAGERIE_ROOT", str(offline / "checkout"))
    assert resolve_robot("menagerie:franka_emika_panda") == path


def test_check_dynamics_refuses_bad_robots_in_one_line(tmp_path, offline, capsys):
    """``irp6 check-dynamics --robot`` exits 2 with one line on stderr, before any work."""
    for value in (str(tmp_path), str(tmp_path / "none.xml"), "menagerie:franka_emika_panda"):
        assert main(["check-dynamics", "--robot", value]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("irp6 check-dynamics: error: --robot")
