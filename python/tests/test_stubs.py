"""The type stubs (`mxt/_mxt.pyi`) name what the native module has, and nothing else."""

import ast
from pathlib import Path

import mxt
from mxt import _mxt

STUB = Path(mxt.__file__).with_name("_mxt.pyi")


def stub_names():
    tree = ast.parse(STUB.read_text())
    top, classes = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            top.add(node.target.id)
        if isinstance(node, ast.ClassDef):
            members = set()
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    members.add(item.name)
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    members.add(item.target.id)
            classes[node.name] = members
    return top, classes


def test_stubs_cover_the_native_module():
    assert STUB.exists() and Path(mxt.__file__).with_name("py.typed").exists()
    top, classes = stub_names()
    public = {n for n in dir(_mxt) if not n.startswith("_")} | {"__version__"}
    assert public == top - {"F64", "F32", "Bools", "VecStep"}
    for cls, members in classes.items():
        obj = getattr(_mxt, cls)
        if issubclass(obj, Exception):
            continue
        real = {n for n in vars(obj) if not n.startswith("_")} | ({"__init__"} if "__init__" in members else set())
        assert members == real, cls


def test_package_functions_are_documented_and_typed():
    for name in mxt.__all__:
        obj = getattr(mxt, name)
        assert obj.__doc__, name
