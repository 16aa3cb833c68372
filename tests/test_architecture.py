"""Import rules of the code base (issue 31), checked on the source text without importing it:

* a private module (``zonojax.mpc._nlp``: a path component that starts with ``_``) is
  imported only from inside the package that owns it (``zonojax.mpc`` and below;
  ``zonojax._checks`` belongs to the whole of ``zonojax``), lazy imports included;
* a private name (``_x``) is imported only from a module of the importer's own package;
* the module-level imports of ``zonojax`` form no cycle;
* ``experiments/`` and ``notebooks/`` use public names only, and ``tests/`` import private
  modules only where a test checks those internals on purpose (``INTERNALS``).
"""

import ast
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "zonojax"

# test file -> the private modules it reaches into, and why
INTERNALS = {
    "test_checks.py": ({"zonojax._checks"}, "unit tests of the argument checkers"),
    "test_cli_errors.py": ({"zonojax.cli._demo", "zonojax.cli._fullorder"},
                           "the CLI's own helpers (output paths, plan files), monkeypatched"),
    "test_cli_weights.py": ({"zonojax.cli._navigate", "zonojax.cli._plan",
                             "zonojax.models._pretrained"},
                            "navigate's labels, diagnostics, note; plan's nets; root patched"),
    "test_crowds_sgan.py": ({"zonojax.sim.crowds._sgan", "zonojax.cli._sgan"},
                            "SGAN's encoder for the pooling reference; the CLI's subset size"),
    "test_crowds_simple.py": ({"zonojax.sim.crowds._simple"}, "the pairwise social forces"),
    "test_fullorder_controller.py": ({"zonojax.fullorder._robot", "zonojax.fullorder._sim"},
                                     "the true CoM of the logs; the backends, monkeypatched"),
    "test_fullorder_kinematics.py": ({"zonojax.fullorder._kinematics"},
                                     "the serial joint order of a leg"),
    "test_fullorder_render.py": ({"zonojax.fullorder._render", "zonojax.fullorder._sim"},
                                 "the GL context cache, monkeypatched; the ticks of a plan"),
    "test_learn.py": ({"zonojax.learn._workflow", "zonojax.mpc._implicit"},
                      "the training workflow, monkeypatched; the equilibrated linear solve"),
    "test_models_nets.py": ({"zonojax.models._pretrained"},
                            "the fine-tuned root, monkeypatched"),
    "test_models_train.py": ({"zonojax.models._train"}, "batch rotation, abstract values"),
    "test_mpc_cli.py": ({"zonojax.cli._plan"}, "the scenario file parser"),
    "test_mpc_reference.py": ({"zonojax.mpc._nlp"}, "the first foot's velocity slack"),
    "test_mpc_safety.py": ({"zonojax.mpc._nlp"}, "the solve context's pedestrian mask"),
    "test_mpc_solver.py": ({"zonojax.mpc._batch", "zonojax.mpc._first_foot", "zonojax.mpc._nets",
                            "zonojax.mpc._nlp"},
                           "the NLP's pieces, the first-foot scan, the batch program"),
    "test_sim_evaluate.py": ({"zonojax.sim.evaluate._loop", "zonojax.sim.evaluate._mpc"},
                             "the compile cache and sharding; the decoupled planner's surgery"),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _is_package(name: str) -> bool:
    return name in MODULES and MODULES[name].name == "__init__.py"


def _targets(importer: str, node):
    """``(module, name)`` pairs an import statement reaches: ``name`` is ``None`` where the
    imported thing is a module of its own."""
    if isinstance(node, ast.Import):
        return [(a.name, None) for a in node.names]
    base = node.module or ""
    if node.level:
        parts = importer.split(".")
        parts = parts if _is_package(importer) else parts[:-1]
        parts = parts[:len(parts) - node.level + 1]
        base = ".".join(parts + ([base] if base else []))
    out = []
    for a in node.names:
        sub = f"{base}.{a.name}"
        out.append((sub, None) if sub in MODULES else (base, a.name))
    return out


def _owner(module: str) -> str | None:
    """The package a private module belongs to (``None`` for a public module)."""
    parts = module.split(".")
    for i, p in enumerate(parts):
        if p.startswith("_"):
            return ".".join(parts[:i])
    return None


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _imports(tree, top_level_only=False):
    if not top_level_only:
        return [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    out = []
    for node in tree.body:  # module level, including under if/try (not in functions)
        if isinstance(node, (ast.If, ast.Try)):
            out += [n for n in ast.walk(node) if isinstance(n, (ast.Import, ast.ImportFrom))]
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            out.append(node)
    return out


def _trees():
    return {m: ast.parse(p.read_text(), str(p)) for m, p in MODULES.items()}


def test_private_modules_are_imported_only_inside_their_package():
    bad = []
    for m, tree in _trees().items():
        for node in _imports(tree):
            for target, _ in _targets(m, node):
                owner = _owner(target)
                if target.startswith("zonojax") and owner is not None and not _inside(m, owner):
                    bad.append(f"{m} (line {node.lineno}) imports {target}")
    assert not bad, "\n".join(bad)


def test_private_names_are_imported_only_within_their_package():
    bad = []
    for m, tree in _trees().items():
        package = m if _is_package(m) else m.rpartition(".")[0]
        for node in _imports(tree):
            for target, name in _targets(m, node):
                if (name and name.startswith("_") and not name.startswith("__")
                        and target.startswith("zonojax") and not _inside(target, package)):
                    bad.append(f"{m} (line {node.lineno}) imports {name} from {target}")
    assert not bad, "\n".join(bad)


def test_no_module_level_import_cycle():
    graph = {m: set() for m in MODULES}
    for m, tree in _trees().items():
        for node in _imports(tree, top_level_only=True):
            if isinstance(node, ast.ImportFrom) and node.module == "__future__":
                continue
            for target, _ in _targets(m, node):
                if target not in MODULES:
                    continue
                # importing a module runs its packages' __init__ first (those that the
                # importer is not already inside)
                parts = target.split(".")
                for i in range(1, len(parts) + 1):
                    t = ".".join(parts[:i])
                    if t in MODULES and t != m and not _inside(m, t):
                        graph[m].add(t)
    # depth-first search; an edge back to a module on the current path closes a cycle
    state, path, cycles = {}, [], []

    def visit(v):
        state[v] = "open"
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == "open":
                cycles.append(path[path.index(w):] + [w])
            elif w not in state:
                visit(w)
        path.pop()
        state[v] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, cycles


def _private_imports(source: str, filename: str) -> set[str]:
    """The private ``zonojax`` modules (or the modules of private names) ``source`` imports."""
    out = set()
    for node in _imports(ast.parse(source, filename)):
        if getattr(node, "level", 0):
            continue
        for target, name in _targets("", node):
            if target.startswith("zonojax") and (
                    _owner(target) is not None or (name and name.startswith("_"))):
                out.add(target)
    return out


def _notebook_code(path: Path) -> str:
    cells = json.loads(path.read_text())["cells"]
    lines = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    return "\n".join(x for x in lines.splitlines() if not x.lstrip().startswith(("%", "!")))


def test_experiments_and_notebooks_use_public_names_only():
    bad = {}
    for p in sorted((ROOT / "experiments").rglob("*.py")):
        bad[str(p.relative_to(ROOT))] = _private_imports(p.read_text(), str(p))
    for p in sorted((ROOT / "notebooks").rglob("*.ipynb")):
        bad[str(p.relative_to(ROOT))] = _private_imports(_notebook_code(p), str(p))
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, bad


def test_tests_reach_into_internals_only_where_listed():
    found = {}
    for p in sorted((ROOT / "tests").rglob("*.py")):
        private = _private_imports(p.read_text(), str(p))
        if private:
            found[p.name] = private
    listed = {name: modules for name, (modules, _why) in INTERNALS.items()}
    assert found == listed
