"""package:// lookup of robot_description_file beyond the venv: the user site of pip --user.

The interpreter runs as its own process with PYTHONUSERBASE pointing at a folder of the test,
holding a cmeel prefix laid out as the example-robot-data wheel lays out its own.
"""
import subprocess
import sys

PROBE = ("from totp_ros.config import resolve_resource; "
         "print(resolve_resource('package://some-robot-data/robots/arm.urdf'))")


def test_a_user_site_install_is_found(tmp_path):
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    urdf = (tmp_path / "lib" / version / "site-packages" / "cmeel.prefix" / "share"
            / "some-robot-data" / "robots" / "arm.urdf")
    urdf.parent.mkdir(parents=True)
    urdf.write_text("<robot name='arm'/>")
    found = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                           env={"PYTHONUSERBASE": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert found.returncode == 0, found.stderr
    assert found.stdout.strip() == str(urdf)


def test_a_missing_package_names_every_place_looked(tmp_path):
    missing = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                             env={"PYTHONUSERBASE": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert missing.returncode != 0
    assert "some-robot-data" in missing.stderr and str(tmp_path) in missing.stderr
