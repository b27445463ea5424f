# SPDX-License-Identifier: GPL-3.0-or-later
"""The house keeps its shape (docs/architecture.md): every import of the
package runs down the layers, no modules import each other in a circle, the
front doors (operators, panels, verbs) import their services where they run
them, operators stay thin, and a file over 600 lines says why at its top.

Read from the source alone (ast), so it needs no Blender and cannot be
fooled by what happens to be imported already."""

import ast

from dmtest import REPO

# What each part of the package may import from the package (stdlib,
# numpy, scipy and bpy are not checked here: test_no_bpy_in_core does core).
ALLOWED = {
    "core": {"core"},
    "bridge": {"core", "bridge"},
    "properties": {"core", "bridge", "properties"},
    "services": {"core", "bridge", "properties", "services"},
    "operators": {"core", "bridge", "properties", "services", "operators"},
    "panels": {"core", "bridge", "properties", "services", "panels"},
    "verbs": {"core", "services", "verbs"},
    "cli": {"core", "extension", "verbs"},
    "commands": {"cli"},
    "handlers": {"services"},
    "extension": {"develop"},
    "develop": set(),
    "__init__": set(),
}
FRONT_DOORS = ("operators", "panels", "verbs", "commands", "handlers")
# Of core a front door imports only the error base: its services do the rest.
FRONT_DOOR_CORE = {"core", "core.errors"}
# Services that mesh-file verbs stand on: no Blender when they are imported.
BPY_FREE_SERVICES = ("services.meshfiles", "services.correspond", "services.analysis",
                     "services.morph", "services.transfer")


def package_files():
    skip = {"tests", "scripts", "benchmarks", "docs", "requirements", "wheels", "dist", "out"}
    for path in sorted(REPO.rglob("*.py")):
        rel = path.relative_to(REPO)
        if rel.parts[0] in skip or rel.parts[0].startswith("."):
            continue
        yield rel, path


def module_name(rel):
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(rel): (rel, path) for rel, path in package_files()}


def imports(path, name):
    """(target module, line, inside a function) for every import of the package."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = []

    def walk(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package[:len(package) - child.level + 1]
                    stem = base + (child.module.split(".") if child.module else [])
                elif child.module and child.module.split(".")[0] == "deformation_morph":
                    stem = child.module.split(".")[1:]
                else:
                    stem = None
                if stem is not None:
                    for alias in child.names:
                        full = ".".join(stem + [alias.name])
                        target = full if full in MODULES else ".".join(stem) or "__init__"
                        found.append((target, child.lineno, in_function))
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == "deformation_morph":
                        found.append((".".join(alias.name.split(".")[1:]), child.lineno,
                                      in_function))
            walk(child, nested)

    walk(tree, False)
    return found


def layer(module):
    return module.split(".")[0] or "__init__"


def test_every_import_runs_down_the_layers():
    wrong = []
    for name, (rel, path) in MODULES.items():
        for target, line, _ in imports(path, name):
            if layer(target) not in ALLOWED[layer(name)]:
                wrong.append(f"{rel}:{line} imports {target}")
            elif (layer(name) in FRONT_DOORS and layer(target) == "core"
                  and target not in FRONT_DOOR_CORE):
                wrong.append(f"{rel}:{line} imports {target} (front doors go through services)")
    assert not wrong, "\n".join(wrong)


def test_front_doors_import_their_services_where_they_run():
    """Registering the add-on and ``dmorph --help`` import no service."""
    wrong = []
    for name, (rel, path) in MODULES.items():
        if layer(name) not in FRONT_DOORS:
            continue
        for target, line, in_function in imports(path, name):
            if layer(target) == "services" and not in_function:
                wrong.append(f"{rel}:{line} imports {target} at the top")
    assert not wrong, "\n".join(wrong)


# Imports inside a function outside the front doors, each with its reason.
LATE_IMPORTS = {
    # A file.blend:Object argument is the one way a mesh-file verb reaches Blender.
    ("services.meshfiles", "bridge.mesh"),
    # Only a checkout is enabled by the development helper, which is not shipped.
    ("extension", "develop"),
}


def test_everything_else_imports_at_the_top():
    wrong = []
    for name, (rel, path) in MODULES.items():
        if layer(name) in FRONT_DOORS or layer(name) == "cli":
            continue
        wrong += [f"{rel}:{line} imports {target} inside a function"
                  for target, line, in_function in imports(path, name)
                  if in_function and (name, target) not in LATE_IMPORTS]
    assert not wrong, "\n".join(wrong)


def test_verbs_import_nothing_heavy_at_the_top():
    heavy = ("numpy", "scipy", "bpy", "bmesh", "mathutils")
    wrong = []
    for name, (rel, path) in MODULES.items():
        if layer(name) not in ("verbs", "cli", "commands", "extension"):
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            wrong += [f"{rel}:{node.lineno} imports {n}" for n in names
                      if n.split(".")[0] in heavy]
    assert not wrong, "\n".join(wrong)


def test_services_of_the_mesh_file_verbs_import_no_blender_at_the_top():
    """Their Blender halves are modules of their own; the one reach into
    Blender (a file.blend:Object argument) is inside a function."""
    closure, todo = set(), list(BPY_FREE_SERVICES)
    while todo:
        name = todo.pop()
        if name in closure:
            continue
        closure.add(name)
        todo += [t for t, _, inner in imports(MODULES[name][1], name) if not inner]
    blender = [n for n in closure if layer(n) in ("bridge", "properties")]
    assert not blender, blender
    for name in closure:
        for node in ast.parse(MODULES[name][1].read_text(encoding="utf-8")).body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""])
                assert not any(n.split(".")[0] in ("bpy", "bmesh", "mathutils") for n in names), \
                    (name, node.lineno)


def test_no_import_circle():
    graph = {name: {t for t, _, _ in imports(path, name) if t in MODULES and t != name}
             for name, (_, path) in MODULES.items()}
    # A package's __init__ that only names its modules is not an edge back to them.
    state, stack, circles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in graph[node]:
            if state.get(nxt) == "open":
                circles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in graph:
        if node not in state:
            visit(node)
    assert not circles, circles


def test_operators_define_no_workflow_functions():
    """An operator reads its settings, calls its service and reports: a
    module-level function there longer than 15 lines is a service in hiding."""
    wrong = []
    for name, (rel, path) in MODULES.items():
        if layer(name) != "operators":
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.FunctionDef) and node.end_lineno - node.lineno + 1 > 15:
                wrong.append(f"{rel}:{node.lineno} {node.name}")
    assert not wrong, wrong


def test_a_long_file_says_why_at_its_top():
    wrong = []
    for name, (rel, path) in MODULES.items():
        text = path.read_text(encoding="utf-8")
        if text.count("\n") > 600:
            doc = ast.get_docstring(ast.parse(text)) or ""
            if "Length:" not in doc:
                wrong.append(f"{rel} ({text.count(chr(10))} lines)")
    assert not wrong, "over 600 lines with no 'Length:' paragraph in the docstring: " + \
        ", ".join(wrong)


def test_no_comment_points_outside_the_repository():
    wrong = [f"{rel}" for rel, path in package_files()
             if "DESIGN \u00a7" in path.read_text(encoding="utf-8")
             or "DESIGN.md" in path.read_text(encoding="utf-8")]
    assert not wrong, wrong


def test_the_architecture_is_written_down():
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    for folder in ("core/", "bridge/", "properties/", "services/", "operators/", "panels/",
                   "verbs/"):
        assert f"`{folder}`" in text, folder
