"""The type stubs (bindings/python/auvnav.pyi) describe the compiled module:
every public function, class and method is there with the module's
parameter names, kinds and defaults, and each has a docstring."""

import ast
import inspect
import pathlib

import auvnav

STUBS = pathlib.Path(__file__).resolve().parents[1] / "auvnav.pyi"

KINDS = {
    "posonly": inspect.Parameter.POSITIONAL_ONLY,
    "args": inspect.Parameter.POSITIONAL_OR_KEYWORD,
    "kwonly": inspect.Parameter.KEYWORD_ONLY,
}


def stub_params(fn, drop_self):
    """[(name, kind, default or inspect.Parameter.empty)] of a stub def."""
    a = fn.args
    out = []
    positional = a.posonlyargs + a.args
    defaults = [inspect.Parameter.empty] * (len(positional) - len(a.defaults)) + [
        ast.literal_eval(d) for d in a.defaults
    ]
    for i, (arg, d) in enumerate(zip(positional, defaults)):
        kind = KINDS["posonly"] if i < len(a.posonlyargs) else KINDS["args"]
        out.append((arg.arg, kind, d))
    for arg, d in zip(a.kwonlyargs, a.kw_defaults):
        out.append((arg.arg, KINDS["kwonly"], inspect.Parameter.empty if d is None else ast.literal_eval(d)))
    if drop_self and out and out[0][0] == "self":
        out = out[1:]
    return out


def runtime_params(obj):
    params = [(p.name, p.kind, p.default) for p in inspect.signature(obj).parameters.values()]
    return params[1:] if params and params[0][0] == "self" else params


def stub_tree():
    tree = ast.parse(STUBS.read_text())
    funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    names = {t.id for n in tree.body if isinstance(n, ast.AnnAssign) for t in [n.target]}
    return funcs, classes, names


def test_every_public_name_has_a_stub():
    funcs, classes, names = stub_tree()
    for name in auvnav.__all__:
        assert name in funcs or name in classes or name in names, f"no stub for auvnav.{name}"


def test_function_stubs_match_the_module():
    funcs, _, _ = stub_tree()
    for name, fn in funcs.items():
        runtime = getattr(auvnav, name)
        assert stub_params(fn, False) == runtime_params(runtime), name
        assert runtime.__doc__ and len(runtime.__doc__) > 40, f"auvnav.{name} has no docstring"


def test_navigator_stubs_match_the_class():
    _, classes, _ = stub_tree()
    cls = auvnav.Navigator
    assert cls.__doc__ and "sample by sample" in cls.__doc__
    members = {n.name: n for n in classes["Navigator"].body if isinstance(n, ast.FunctionDef)}
    public = {n for n in dir(cls) if not n.startswith("_")}
    assert public == set(members) - {"__init__"}, "stub members differ from the class's"
    assert stub_params(members["__init__"], True) == runtime_params(cls)
    for name, fn in members.items():
        if name == "__init__":
            continue
        attr = inspect.getattr_static(cls, name)
        decorators = {d.id for d in fn.decorator_list if isinstance(d, ast.Name)}
        if "property" in decorators:
            assert inspect.isgetsetdescriptor(attr) or isinstance(attr, property), name
        else:
            is_static = isinstance(attr, staticmethod) or "staticmethod" in decorators
            assert stub_params(fn, not is_static) == runtime_params(getattr(cls, name)), name
        assert getattr(cls, name).__doc__, f"Navigator.{name} has no docstring"


def test_defaults_are_the_cli_defaults():
    # The library's constants (the CLI's clap defaults are checked against
    # them in src/study/cli.rs) against the module's signatures.
    d = auvnav.DEFAULTS
    for fn in (auvnav.run, auvnav.Navigator.from_log, auvnav.Navigator):
        p = inspect.signature(fn).parameters
        assert p["backend"].default == d["backend"] and p["seed"].default == d["seed"]
    assert inspect.signature(auvnav.run).parameters["init"].default == d["init"]
    assert inspect.signature(auvnav.run).parameters["rate"].default == d["rate"]
