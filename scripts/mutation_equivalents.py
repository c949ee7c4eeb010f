"""The surviving mutants of `scripts/mutation.py` that no test can kill, and why.

Each entry: mutant name -> (the line the mutant adds, as `mutmut show` prints it, stripped; the
reason the change means the same thing to every caller). The script checks the line, so an entry
goes stale (and is reported) when the code it explains changes.
"""

from __future__ import annotations

_PARTS = "a path that is not a string must fail with 'must look like': the next line refuses it when any one of the three parts is empty, and the mutant still leaves two of them empty"
_BIND = "Signature.bind only checks that two positional arguments fit the signature; it never looks at their values"

EQUIVALENT: dict[str, tuple[str, str]] = {
    "agents.cost.x_load_cost_function__mutmut_7": (
        'module_name, sep, attr = path.partition(":") if isinstance(path, str) else ("XXXX", "", "")',
        _PARTS,
    ),
    "agents.cost.x_load_cost_function__mutmut_8": (
        'module_name, sep, attr = path.partition(":") if isinstance(path, str) else ("", "XXXX", "")',
        _PARTS,
    ),
    "agents.cost.x_load_cost_function__mutmut_9": (
        'module_name, sep, attr = path.partition(":") if isinstance(path, str) else ("", "", "XXXX")',
        _PARTS,
    ),
    "agents.cost.x_load_cost_function__mutmut_36": (
        "inspect.signature(obj).bind(None, 0.0)",
        _BIND,
    ),
    "agents.cost.x_load_cost_function__mutmut_37": (
        "inspect.signature(obj).bind(CostParams(), None)",
        _BIND,
    ),
    "agents.cost.x_load_cost_function__mutmut_41": (
        "inspect.signature(obj).bind(CostParams(), 1.0)",
        _BIND,
    ),
}
