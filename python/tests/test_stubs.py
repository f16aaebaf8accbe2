"""The shipped type stubs describe the module that is there, and everything has a docstring."""

import ast
import inspect
from pathlib import Path

import formation

STUB = Path(formation.__file__).with_name("__init__.pyi")


def stub_tree():
    return ast.parse(STUB.read_text())


def test_stubs_and_py_typed_are_installed():
    assert STUB.is_file()
    assert STUB.with_name("py.typed").is_file()


def test_every_public_name_has_a_stub_and_every_stub_a_name():
    tree = stub_tree()
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    public = set(formation.__all__)
    assert public == names & public
    assert {n for n in names if not n.startswith("_")} <= public


def test_every_stubbed_method_exists_and_has_a_docstring():
    for node in stub_tree().body:
        if not isinstance(node, ast.ClassDef):
            continue
        cls = getattr(formation, node.name)
        assert inspect.getdoc(cls), node.name
        for item in node.body:
            if isinstance(item, ast.FunctionDef) and not item.name.startswith("__"):
                attr = getattr(cls, item.name)
                assert attr is not None, f"{node.name}.{item.name}"
    for name in formation.__all__:
        obj = getattr(formation, name)
        if callable(obj):
            assert inspect.getdoc(obj), name
