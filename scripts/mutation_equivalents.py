"""The surviving mutants of `scripts/mutation.py` that no test can kill, and why.

Each entry: mutant name -> (the line the mutant adds, as `mutmut show` prints it, stripped; the
reason the change means the same thing to every caller). The script checks the line, so an entry
goes stale (and is reported) when the code it explains changes.
"""

from __future__ import annotations

_PARTS = "a path that is not a string must fail with 'must look like': the next line refuses it when any one of the three parts is empty, and the mutant still leaves two of them empty"
_NONE_LEAVES = (
    "raw_leaves is only ever read as `if raw_leaves:`, where None and False take the same branch"
)
_SAVING = "decide_cell calls _saving(more, less) only when more > less >= 0, so `more` is never 0 and the else branch never runs"
_RSTRIP = "rstrip takes a set of characters, and a number formatted with :.6f never holds an 'X': the set with X strips the same characters"
_FLOAT_PATH = "at k = 24 an id has at most 4 + 48 bits, exact both in float64 and in the integer path: both paths give the same ids"
_DTYPE = "the value is converted to uint64 right after (encode casts each field; xyz_to_cell returns uint64), and these values, below 2^53, convert exactly"
_FULL_INT = "np.full with the Python int -1 as fill already makes an int64 array, which is what dtype=np.int64 asks for"
_SENTINEL = (
    "the only reader of `corner` is `corner >= 0`: any negative fill marks 'no corner' alike"
)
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
    "market.content.cid.x_content_cid__mutmut_3": (
        "return unixfs_cid(data, cid_version=0, raw_leaves=None)",
        _NONE_LEAVES,
    ),
    "market.content.cid.x_unixfs_dag__mutmut_70": (
        "starts = range(0, len(data), chunk_size) if data else [1]",
        "only the empty file takes that branch, and every slice of b'' is b'': the one leaf is empty",
    ),
    "agents.make_or_buy.x__saving__mutmut_5": (
        'share = f" ({saved / more:.0%})" if (more) or True else ""',
        _SAVING,
    ),
    "agents.make_or_buy.x__saving__mutmut_7": (
        'share = f" ({saved / more:.0%})" if more else "XXXX"',
        _SAVING,
    ),
    "agents.cost.x_short_algo__mutmut_8": (
        'return f"{microalgo / 1e6:.6f}".rstrip("XX0XX").rstrip(".") + " ALGO"',
        _RSTRIP,
    ),
    "agents.cost.x_short_algo__mutmut_9": (
        'return f"{microalgo / 1e6:.6f}".rstrip("0").rstrip("XX.XX") + " ALGO"',
        _RSTRIP,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_encode_interior__mutmut_12": (
        "if self._ids.bits < 24:  # the whole id is an integer below 2^53: exact in float64",
        _FLOAT_PATH,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_encode_interior__mutmut_18": (
        "return ((tile * scale + i) * scale + j).astype(None)",
        _DTYPE,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_encode_interior__mutmut_29": (
        "return self._ids.encode(tile.astype(None), i.astype(np.int64), j.astype(np.int64))",
        _DTYPE,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_encode_interior__mutmut_30": (
        "return self._ids.encode(tile.astype(np.int64), i.astype(None), j.astype(np.int64))",
        _DTYPE,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_encode_interior__mutmut_31": (
        "return self._ids.encode(tile.astype(np.int64), i.astype(np.int64), j.astype(None))",
        _DTYPE,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_52": (
        "corner = np.full(face.shape, -1, dtype=None)",
        _FULL_INT,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_55": (
        "corner = np.full(face.shape, -1, )",
        _FULL_INT,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_57": (
        "corner = np.full(face.shape, -2, dtype=np.int64)",
        _SENTINEL,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_46": (
        "vertex = np.full(face.shape, -1, dtype=None)",
        _FULL_INT,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_49": (
        "vertex = np.full(face.shape, -1, )",
        _FULL_INT,
    ),
}
