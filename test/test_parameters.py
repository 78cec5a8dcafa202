"""The parameters' one home (origami_arm_vs/parameters.py): the nodes declare exactly its
tables, doc/parameters.md is generated from it, and every config file names only what a node
declares, with the type it declares."""
import ast
import dataclasses
import pathlib

import pytest
import yaml

from origami_arm_vs.runtime import node_parameters as registry
from origami_arm_vs.parameters import DIMENSIONLESS, Param, from_parameters, param, params_of
from origami_arm_vs.runtime.node_parameters import markdown, node_parameters

ROOT = pathlib.Path(__file__).resolve().parents[1]
NODES = ROOT / "origami_arm_vs" / "nodes"
TABLES = node_parameters()


def test_doc_parameters_md_is_generated_from_the_home():
    doc = (ROOT / "doc" / "parameters.md").read_text()
    assert doc == markdown(), ("doc/parameters.md is out of date: "
                               "python -m origami_arm_vs.runtime.node_parameters --markdown > doc/parameters.md")


def test_the_doc_lists_every_parameter_of_every_node():
    doc = markdown()
    for node, table in TABLES.items():
        section = doc.split(f"## {node}\n", 1)[1].split("\n## ", 1)[0]
        for p in table:
            assert f"| `{p.name}` |" in section, (node, p.name)


@pytest.mark.parametrize("node", sorted(TABLES))
def test_every_parameter_has_a_description_a_unit_and_an_allowed_default(node):
    names = [p.name for p in TABLES[node]]
    assert len(names) == len(set(names)), f"{node} declares a name twice"
    for p in TABLES[node]:
        assert p.description.strip() and p.unit.strip(), p
        assert p.default is None or p.problem(p.default) is None, p


def _declared_tables(path: pathlib.Path) -> list[str]:
    """The names passed as the table to ``declare_parameters(self, <table>)`` in a node module."""
    tree = ast.parse(path.read_text())
    return [call.args[1].id for call in ast.walk(tree)
            if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "declare_parameters"
            and len(call.args) == 2 and isinstance(call.args[1], ast.Name)]


@pytest.mark.parametrize("node", sorted(TABLES))
def test_each_node_declares_its_table_through_the_one_helper(node):
    pytest.importorskip("rclpy")
    path = NODES / f"{node}.py"
    source = path.read_text()
    tables = _declared_tables(path)
    assert len(tables) == 1, f"{node} must declare its parameters with one declare_parameters call, got {tables}"
    module = __import__(f"origami_arm_vs.nodes.{node}", fromlist=["_"])
    assert getattr(module, tables[0]) is TABLES[node], f"{node} declares {tables[0]}, not its registered table"
    assert "declare_parameter(" not in source and "lambda name, default" not in source


def test_no_node_module_declares_parameters_on_its_own():
    for path in NODES.glob("*.py"):
        if path.name != "common.py":
            assert "declare_parameter(" not in path.read_text(), path.name


def test_one_name_per_quantity():
    names = {p.name for table in TABLES.values() for p in table}
    # The serial port and the web server's port are two things; the tendon limits one.
    assert "port" not in names and {"serial_port", "http_port"} <= names
    assert not {"tendon_length_min_mm", "tendon_length_max_mm"} & names
    for node in ("arm_simulator", "arc_fitter", "reference_generator", "servo_controller", "reference_tool"):
        assert "n_modules" in {p.name for p in TABLES[node]}, node
    for path in NODES.glob("*.py"):
        assert "n = 2\n" not in path.read_text() and "self.n = 2\n" not in path.read_text(), path.name


def _type_ok(p: Param, value) -> bool:
    """``value`` (from YAML) has the ROS type ``p`` declares (an int is no double: rclpy refuses it)."""
    want = {"bool": bool, "integer": int, "double": float, "string": str}[p.type_name.rstrip("[]")]
    values = value if p.type_name.endswith("[]") else [value]
    if p.type_name.endswith("[]") and not isinstance(value, list):
        return False
    return all(type(x) is want for x in values)


def _sections(path: pathlib.Path) -> dict:
    return {k: (v or {}).get("ros__parameters", {}) or {} for k, v in (yaml.safe_load(path.read_text()) or {}).items()}


def _check_file(sections: dict, where: str) -> None:
    by_node = {node: {p.name: p for p in table} for node, table in TABLES.items()}
    for section, values in sections.items():
        if section == "/**":
            for name, value in values.items():
                declaring = [t[name] for t in by_node.values() if name in t]
                assert declaring, f"{where}: /** sets {name}, which no node declares"
                assert all(_type_ok(p, value) for p in declaring), f"{where}: /** {name}: {value!r} has the wrong type"
                assert all(p.problem(value) is None for p in declaring), f"{where}: /** {name}: {value!r}"
            continue
        assert section in by_node, f"{where}: section {section} is no node"
        for name, value in values.items():
            assert name in by_node[section], f"{where}: {section} declares no parameter {name}"
            p = by_node[section][name]
            assert _type_ok(p, value), f"{where}: {section}.{name}: {value!r} is not a {p.type_name}"
            assert p.problem(value) is None, f"{where}: {p.problem(value)}"


def test_the_config_check_catches_a_bad_name_a_bad_type_and_a_bad_value():
    for bad in ({"servo_controller": {"gian": 1.0}}, {"servo_controller": {"gain": 1}},
                {"servo_controller": {"eta": 2.0}}, {"/**": {"n_module": 2}}, {"/**": {"n_modules": 2.0}},
                {"tendon_driver": {"tendon_min_mm": 80.0}}, {"no_such_node": {}}):
        with pytest.raises(AssertionError):
            _check_file(bad, "probe")


@pytest.mark.parametrize("name", ["params.yaml", "external.yaml"])
def test_config_files_name_only_declared_parameters(name):
    _check_file(_sections(ROOT / "config" / name), name)


def test_params_yaml_keeps_only_what_differs_from_the_defaults():
    sections = _sections(ROOT / "config" / "params.yaml")
    for section, values in sections.items():
        if section == "/**":
            continue  # the geometry every node shares stays written out
        table = {p.name: p for p in TABLES[section]}
        same = [n for n, v in values.items() if table[n].default == (tuple(v) if isinstance(v, list) else v)]
        assert not same, f"params.yaml {section} repeats defaults: {same}"


def test_the_hil_overlay_names_declared_parameters(tmp_path):
    from origami_arm_vs.runtime import launch

    launch.hil_setup([], tmp_path)
    _check_file(_sections(tmp_path / "hil_params.yaml"), "hil overlay")


def test_tool_url_reads_the_http_port(tmp_path):
    from origami_arm_vs.runtime.launch import tool_url

    assert tool_url([]) == "http://127.0.0.1:8080/"
    f = tmp_path / "p.yaml"
    f.write_text("reference_tool:\n  ros__parameters:\n    http_port: 9123\n    address: 0.0.0.0\n")
    assert tool_url([f]) == "http://127.0.0.1:9123/"
    f.write_text("reference_tool:\n  ros__parameters:\n    http_port: 0\n")
    assert "free port" in tool_url(f)


# ------------------------------------------------------------------ the Param record itself
def test_bounds_choices_and_arrays():
    p = Param("x", 1.0, "s", "a time", low=0.0, high=2.0)
    assert p.problem(0.0) is None and p.problem(2.0) is None
    assert "x must be in [0, 2] s, got 2.5" in p.problem(2.5) and p.problem(-1e-9)
    g = Param("g", (1.0, 1.0), DIMENSIONLESS, "gains", gt=0.0)
    assert g.problem((1.0, 0.5)) is None and "g must be > 0, got" in g.problem((1.0, 0.0))
    c = Param("c", "a", "-", "a choice", choices=("a", "b"))
    assert c.problem("b") is None and "one of a, b" in c.problem("z")
    assert Param("n", 2, DIMENSIONLESS, "n").type_name == "integer"
    assert Param("o", None, "px", "unset").type_name == "double[]"
    assert Param("j", ["a", "b"], "-", "names").default == ("a", "b")


def test_a_param_needs_a_unit_a_description_and_an_allowed_default():
    with pytest.raises(ValueError):
        Param("x", 1.0, "", "no unit")
    with pytest.raises(ValueError):
        Param("x", 1.0, "s", "")
    with pytest.raises(ValueError):
        Param("x", -1.0, "s", "default below the bound", low=0.0)
    with pytest.raises(ValueError):
        Param("x", 1.0, "s", "two lower bounds", low=0.0, gt=0.0)


def test_field_metadata_is_the_default_and_fills_the_dataclass():
    @dataclasses.dataclass(frozen=True)
    class Cfg:
        rate: float = param(10.0, "Hz", "a rate", gt=0.0, name="rate_hz")
        fixed: int = 3

    (p,) = params_of(Cfg)
    assert (p.name, p.default, p.field, p.unit) == ("rate_hz", 10.0, "rate", "Hz")
    assert Cfg().rate == 10.0
    assert from_parameters(Cfg, {"rate_hz": 5.0}, fixed=4) == Cfg(5.0, 4)
    assert from_parameters(Cfg, {}) == Cfg()


def test_a_node_default_is_its_dataclass_default():
    from origami_arm_vs.control.servo import ServoConfig
    from origami_arm_vs.driver.serial_link import LinkConfig

    servo = {p.name: p.default for p in TABLES["servo_controller"]}
    assert servo["gain"] == ServoConfig().gain and servo["tendon_min_mm"] == ServoConfig().tendon_min_mm
    assert {p.name: p.default for p in TABLES["tendon_driver"]}["serial_port"] == LinkConfig().port


def test_the_generator_and_the_tool_preview_share_the_ik_settings():
    gen = {p.name: p for p in TABLES["reference_generator"]}
    tool = {p.name: p for p in TABLES["reference_tool"]}
    for name in ("ik_margin", "clearance_px", "tendon_offset_mm", "tendon_min_mm", "tendon_max_mm"):
        assert gen[name] is tool[name], name


def test_markdown_entry_point(capsys):
    assert registry.main(["--markdown"]) == 0
    assert capsys.readouterr().out == markdown()
    assert registry.main([]) == 2
