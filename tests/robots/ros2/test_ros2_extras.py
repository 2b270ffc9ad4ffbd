"""Without zenoh or rosbags the ROS 2 modules still import, and using them names the extra."""

import subprocess
import sys

import pytest

from formationlab.robots.link import LinkError
from formationlab.robots.ros2 import messages


def test_modules_import_without_the_extras() -> None:
    code = (
        "import sys; sys.modules['zenoh'] = None; sys.modules['rosbags'] = None\n"
        "import formationlab.robots.ros2 as r\n"
        "import formationlab.robots.ros2.emulator, formationlab.robots.ros2.link\n"
        "print(sorted(r.__all__))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Ros2Link" in out.stdout


def test_missing_zenoh_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from formationlab.robots.ros2 import Ros2Emulator, Ros2Link

    monkeypatch.setitem(sys.modules, "zenoh", None)
    with pytest.raises(
        LinkError, match=r"--link ros2 needs the Python package 'zenoh' \(eclipse-zenoh\).*robots"
    ):
        Ros2Link(["robot0"])
    with pytest.raises(LinkError, match=r"'zenoh' \(eclipse-zenoh\)"):
        Ros2Emulator(1)


def test_missing_rosbags_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from formationlab.robots.ros2 import Ros2Link

    messages.typestore.cache_clear()
    monkeypatch.setitem(sys.modules, "rosbags", None)
    try:
        with pytest.raises(LinkError, match=r"needs the Python package 'rosbags'.*formationlab\[robots\]"):
            Ros2Link(["robot0"])
    finally:
        messages.typestore.cache_clear()
