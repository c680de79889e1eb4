"""The leaf registry, leaf declarations and the Leaf base class (params, ports, backends, recorder)."""

from __future__ import annotations

import py_trees
import pytest
from py_trees.common import Status

from executive.trees.declarations import Param, Read, Write
from executive.trees.leaf import Leaf
from executive.trees.registry import REQUIRED, Registry, load_plugins


class Servo(Leaf):
    """Servo until converged."""

    PARAMS = (Param("theta_deg", float, 0.1, "deg", "rotation threshold"),
              Param("code", str, REQUIRED, "", "the station"),
              Param("mode", str, "fine", choices=("fine", "coarse")))
    PORTS = (Read("expected", "station/M2P_expected", "the expected pose"),
             Write("waypoints", "waypoints", "poses reached"))
    BACKENDS = ("arm", "clock")

    def update(self) -> Status:
        self.write("waypoints", [*self.read("waypoints", default=[]), self.read("expected")])
        return Status.SUCCESS


class Recorder:
    def __init__(self) -> None:
        self.writes: list[tuple] = []

    def on_write(self, path: str, key: str, value: object) -> None:
        self.writes.append((path, key, value))


class TestRegistry:
    def test_register_and_get(self):
        """@register names a class; the registry also knows the built-ins."""
        registry = Registry()
        registry.register("local_fine_servo")(Servo)
        assert registry.get("local_fine_servo") is Servo
        assert Servo.skill == "local_fine_servo"
        assert {"success", "failure", "running", "wait", "check_blackboard"} <= set(registry.names())
        assert "local_fine_servo" in registry

    def test_refuses_a_second_class_under_one_name(self):
        """A name taken by another class is refused, naming the holder."""
        registry = Registry()
        registry.add("servo", Servo)

        class Other(Servo):
            pass

        with pytest.raises(ValueError, match=r"already registered to .*Servo"):
            registry.add("servo", Other)

    @pytest.mark.parametrize("name", ["sequence", "retry", "subtree", "for_each"])
    def test_refuses_built_in_kind_names(self, name):
        """Names of composites, decorators and structural kinds cannot be leaves."""
        with pytest.raises(ValueError, match="built-in node kind"):
            Registry().add(name, Servo)

    def test_refuses_non_leaf_classes(self):
        """Only Leaf subclasses can be registered."""
        with pytest.raises(TypeError, match="subclass of executive.trees.leaf.Leaf"):
            Registry().add("seq", py_trees.composites.Sequence)

    @pytest.mark.parametrize(("attribute", "value", "message"), [
        ("PARAMS", (Param("a", int), Param("a", int)), "unique identifier names"),
        ("PARAMS", ("a",), r"expected Param\(\.\.\.\) entries"),
        ("PARAMS", (Param("a", int, "three"),), "default of 'a': expected integer"),
        ("PORTS", (Read("p", "k"), Write("p", "k")), "unique identifier port names"),
        ("PORTS", (Read("p", "bad key"),), "without spaces"),
    ])
    def test_refuses_bad_declarations(self, attribute, value, message):
        """Malformed declarations fail at registration, not at run time."""
        bad = type("Bad", (Servo,), {attribute: value})
        with pytest.raises(ValueError, match=message):
            Registry().add("bad", bad)

    def test_load_plugins_without_package(self):
        """A plugin package that does not exist is not an error."""
        assert load_plugins("executive.no_such_package") is False


class TestLeaf:
    def test_defaults_and_keys(self):
        """Construction fills defaults and resolves ports to absolute keys; nothing else happens."""
        leaf = Servo("fine", {"code": "020812"}, {"waypoints": "station/020812/waypoints"})
        assert leaf.params == {"theta_deg": 0.1, "code": "020812", "mode": "fine"}
        assert leaf.keys == {"expected": "/station/M2P_expected", "waypoints": "/station/020812/waypoints"}
        assert leaf.backends == {}

    @pytest.mark.parametrize(("params", "message"), [
        ({}, "parameter 'code' is required"),
        ({"code": "A", "theta": 1.0}, r"unknown parameters \['theta'\]"),
        ({"code": "A", "theta_deg": "x"}, "expected number \\(deg\\), found 'x'"),
        ({"code": "A", "mode": "medium"}, "expected one of 'fine', 'coarse'"),
    ])
    def test_bad_params_on_direct_construction(self, params, message):
        """Building a leaf in code checks its params like the loader does."""
        with pytest.raises(ValueError, match=message):
            Servo("fine", params)

    def test_setup_requires_declared_backends(self):
        """setup() names the backends a leaf needs and those it got."""
        leaf = Servo("fine", {"code": "A"})
        with pytest.raises(ValueError, match=r"needs backends \['arm'\], got \['clock'\]"):
            leaf.setup(clock=object())
        leaf.setup(arm="ARM", clock="CLOCK", rng=None)
        assert leaf.backend("arm") == "ARM"
        with pytest.raises(KeyError, match="no backend 'cameras'"):
            leaf.backend("cameras")

    def test_read_write_through_blackboard_and_recorder(self):
        """Writes land at the remapped key and are reported to the recorder with the node's path."""
        recorder = Recorder()
        leaf = Servo("fine", {"code": "A"}, {"expected": "station/A/expected", "waypoints": "station/A/waypoints"})
        leaf.path = "job/station[A]/fine"
        leaf.setup(arm=1, clock=2, recorder=recorder)
        py_trees.blackboard.Blackboard.set("/station/A/expected", "M2P_e")
        leaf.tick_once()
        leaf.tick_once()
        assert leaf.status == Status.SUCCESS
        assert py_trees.blackboard.Blackboard.get("/station/A/waypoints") == ["M2P_e", "M2P_e"]
        assert recorder.writes == [("job/station[A]/fine", "/station/A/waypoints", ["M2P_e"]),
                                   ("job/station[A]/fine", "/station/A/waypoints", ["M2P_e", "M2P_e"])]

    def test_read_errors(self):
        """Reading an unwritten key or an undeclared port, or writing a read port, names the problem."""
        leaf = Servo("fine", {"code": "A"})
        with pytest.raises(KeyError, match="'/station/M2P_expected' .* has not been written"):
            leaf.read("expected")
        with pytest.raises(KeyError, match="no port 'pose'"):
            leaf.read("pose")
        with pytest.raises(KeyError, match="no write port 'expected'"):
            leaf.write("expected", 1)

    def test_describe(self):
        """describe() lists params with units and defaults and ports with keys."""
        text = Servo.describe()
        assert "param theta_deg: number (deg), default 0.1. rotation threshold" in text
        assert "param code: string, required. the station" in text
        assert "write waypoints -> waypoints. poses reached" in text
