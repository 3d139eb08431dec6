"""The vendored crtk_msgs: genpy generates them, they serialise as ROS 1 does, and their md5sums match crtk_msgs'."""

from __future__ import annotations

import importlib.util
import io
import struct
import sys
from pathlib import Path

import pytest

from cosurgeon.robots import ros
from tests.robots.conftest import needs_ros

pytestmark = [needs_ros, pytest.mark.ros]

#: md5sum of crtk_msgs/operating_state as crtk_msgs' own generated code declares it (the rosserial, roslisp, roseus and
#: rosnodejs generated crtk_msgs/operating_state in public repositories all give this value).
OPERATING_STATE_MD5 = "b1bd4021639d9d9c5fbfff78d6ff3158"
#: md5sum of "std_msgs/Header header + string string": crtk_msgs/StringStamped. No crtk_msgs build carrying it was
#: found in public code; robotnik_msgs/StringStamped, with the same two fields, declares this value.
STRING_STAMPED_MD5 = "5e3e46086181199270f1ac3a28a5977f"


def _load(path: Path, name: str) -> object:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_generation_into_a_fresh_cache(tmp_path: Path) -> None:
    root = ros.ensure_crtk_msgs(tmp_path)
    msg_dir = root / "crtk_msgs" / "msg"
    names = sorted(p.name for p in msg_dir.glob("_*.py") if p.name != "__init__.py")
    assert names == [
        "_CartesianImpedance.py",
        "_CartesianImpedanceHalfPlaneGains.py",
        "_OperatingState.py",
        "_StringStamped.py",
        "_operating_state.py",
    ]
    assert "from ._operating_state import *" in (msg_dir / "__init__.py").read_text()
    assert ros.ensure_crtk_msgs(tmp_path) == root  # cached: the second call generates nothing
    mod = _load(msg_dir / "_operating_state.py", "gen_operating_state")
    assert mod.operating_state._md5sum == OPERATING_STATE_MD5  # type: ignore[attr-defined]
    assert mod.operating_state._type == "crtk_msgs/operating_state"  # type: ignore[attr-defined]


def test_operating_state_md5_and_round_trip() -> None:
    crtk = ros.ensure_crtk_msgs_module()
    rospy = ros.import_rospy()
    assert crtk.operating_state._md5sum == OPERATING_STATE_MD5
    assert crtk.OperatingState._md5sum == OPERATING_STATE_MD5  # crtk_msgs >= 1.1's name for the same message
    assert crtk.StringStamped._md5sum == STRING_STAMPED_MD5
    msg = crtk.operating_state(state="ENABLED", is_homed=True, is_busy=False)
    msg.header.seq, msg.header.stamp, msg.header.frame_id = 7, rospy.Time(12, 345), "PSM1"
    buf = io.BytesIO()
    msg.serialize(buf)
    data = buf.getvalue()
    # The ROS 1 wire format, written out by hand: Header (seq, secs, nsecs, frame_id), state, is_homed, is_busy.
    expected = struct.pack("<III", 7, 12, 345) + struct.pack("<I", 4) + b"PSM1"
    expected += struct.pack("<I", 7) + b"ENABLED" + b"\x01\x00"
    assert data == expected
    back = crtk.operating_state().deserialize(data)
    assert (back.state, back.is_homed, back.is_busy, back.header.stamp, back.header.frame_id) == (
        "ENABLED",
        True,
        False,
        rospy.Time(12, 345),
        "PSM1",
    )
    cmd = crtk.StringStamped(string="enable")
    buf = io.BytesIO()
    cmd.serialize(buf)
    assert crtk.StringStamped().deserialize(buf.getvalue()).string == "enable"


def test_generated_package_is_first_on_the_path_and_holds_only_crtk_msgs() -> None:
    crtk = ros.ensure_crtk_msgs_module()
    pkg_root = Path(crtk.__file__).resolve().parents[2]
    assert sorted(p.name for p in pkg_root.iterdir()) == ["crtk_msgs"]
    assert str(pkg_root) in sys.path
