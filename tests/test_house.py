"""The house rules of the source tree, checked on its syntax: what the developers' guide and issue 40 ask of
every module (small functions, option objects instead of long argument lists, the chain's name parsed only
where a user types it)."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "jaxcable"
MAX_LINES = 80  # a function readable in one sitting
MAX_PARAMETERS = 8  # beyond this, an option object


def _functions():
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(PACKAGE.parent), node


def test_no_function_is_longer_than_80_lines():
    long = [f"{path}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
            for path, node in _functions() if node.end_lineno - node.lineno + 1 > MAX_LINES]
    assert not long, long


def test_no_public_function_takes_more_than_8_parameters():
    """Beyond 8, settings go into an option object (`Rig`, `Record`, `Batching`, `Fit`, `Holdout`,
    `Identification`, an integrator's ``substeps``); ``self``, ``*args`` and ``**kwargs`` do not count."""
    many = []
    for path, node in _functions():
        args = node.args
        names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
        count = len(names) - (names[:1] in (["self"], ["cls"]))
        if count > MAX_PARAMETERS and not node.name.startswith("_"):
            many.append(f"{path}:{node.lineno} {node.name} ({count})")
    assert not many, many


def test_the_chain_name_is_parsed_only_by_the_cli_and_the_file_readers():
    """``"planar"`` / ``"3d"`` become a `Chain` in `cli.py` and `io/` (`chains.chain_for`); every analysis
    takes the instance."""
    parsers = {str(path) for path, node in _calls("chain_for")}
    assert parsers and all(p == "jaxcable/cli.py" or p.startswith("jaxcable/io/") for p in parsers), parsers


def _calls(name: str):
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) == name:
                yield path.relative_to(PACKAGE.parent), node


def test_the_package_root_holds_the_users_api_not_the_building_blocks():
    """What a user calls is at ``jaxcable``; the chain's energy functions, the block-tridiagonal kernels
    and the integrators' parts stay in their sub-packages (issue 40: from 197 root names to under 150)."""
    import jaxcable as jc

    names = [n for n in dir(jc) if not n.startswith("_") and not isinstance(getattr(jc, n), type(jc))]
    assert len(names) < 150, len(names)
    building = {"jaxcable.solvers.blocks", "jaxcable.solvers.end_rates", "jaxcable.physics.model",
                "jaxcable.physics.spatial"}
    leaked = [n for n in names if getattr(getattr(jc, n), "__module__", None) in building
              and callable(getattr(jc, n)) and n not in ("Discretisation", "discretise")]
    assert not leaked, leaked
