"""The import rules of ARCHITECTURE.md: couplet.run -> couplet.solvers -> couplet.interface, one way.

The coupling library (interface/) imports nothing else of couplet; the solvers never import the run
layer (couplet.run) or the command (couplet.cli); a third-party program needs the library alone.
"""
import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"couplet.interface": ROOT / "interface", "couplet.solvers": ROOT / "solvers",
            "couplet.run": ROOT / "couplet" / "run"}


def imports(path: Path, package: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in a module of `package` (relative ones resolved)."""
    rel = path.relative_to(PACKAGES[package]).with_suffix("").parts
    here = [*package.split("."), *rel[:-1]]   # the package a relative import starts from
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            found.append((node.lineno, name))
            # `from couplet import run` names a module too
            found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names if name == "couplet"]
    return found


def offenders(package: str, allowed) -> list[str]:
    bad = []
    for path in sorted(PACKAGES[package].rglob("*.py")):
        for line, name in imports(path, package):
            if (name == "couplet" or name.startswith("couplet.")) and not allowed(name):
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {name}")
    return bad


def test_the_import_walker_resolves_relative_imports():
    """The rule tests below rely on it: a relative import that climbs out of the library is seen."""
    names = [n for _, n in imports(ROOT / "interface" / "transport" / "mpi.py", "couplet.interface")]
    assert "couplet.interface.errors" in names and "couplet.interface.transport.base" in names
    names = [n for _, n in imports(ROOT / "couplet" / "run" / "launch.py", "couplet.run")]
    assert "couplet.run.case" in names and "couplet.solvers.common.rundir" in names


def test_the_coupling_library_imports_nothing_else_of_couplet():
    assert offenders("couplet.interface", lambda n: n.startswith("couplet.interface")) == []


def test_solvers_never_import_the_run_layer():
    ok = ("couplet.interface", "couplet.solvers")
    assert offenders("couplet.solvers", lambda n: n.startswith(ok)) == []


def test_importing_the_library_loads_no_solver_and_no_run_layer_module():
    code = ("import sys, couplet.interface, couplet.interface.algorithms, couplet.interface.transport.inproc;"
            " print(sorted(m for m in sys.modules if m.startswith(('couplet.solvers', 'couplet.run'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_third_party_test_program_uses_the_library_alone():
    tree = ast.parse((ROOT / "tests" / "mpi" / "programs" / "peer.py").read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    couplet = {n for n in names if n.split(".")[0] == "couplet"}
    assert couplet and all(n.startswith("couplet.interface") for n in couplet), couplet


MPI_MODULES = {"interface/transport/__init__.py", "interface/transport/mpi.py",      # the library's transport
               "solvers/particles/decomposition.py"}            # the particle engine's decomposition module


def test_mpi4py_is_imported_only_by_the_transport_and_the_decomposition_layer():
    """MPI stays in the transport and the particle decomposition (ARCHITECTURE.md); the solver entry
    points reach it through the driver and the engine, never by importing mpi4py themselves."""
    bad = []
    for package in PACKAGES:
        for path in sorted(PACKAGES[package].rglob("*.py")):
            where = str(path.relative_to(ROOT))
            bad += [f"{where}:{line}" for line, name in imports(path, package)
                    if name and name.split(".")[0] == "mpi4py" and where not in MPI_MODULES]
    assert not bad, f"mpi4py imported outside the transport / decomposition layer: {bad}"
