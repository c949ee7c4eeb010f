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
_CORNER_0 = "corner 0 of every face is the face's origin, (0, 0) in its frame, which is its diamond's origin: its encoded id is already that pentagon's id (checked for GP(1,0) to GP(5,3)), so marking it or not gives the same ids"
_T1_CORNER = "on a closed face an edge value of 1 beside another edge value of 0 occurs only when T = 1 (lattice points on an edge are T/gcd(m, n) apart in that value), and there the point is the next corner, which the next line marks again"
_POLE_D = "d only picks a diamond for ids off the poles; a pole id's face, a and b are replaced by its pentagon's a few lines below, and d[origin] excludes the poles"
_DIAGONAL = "x == 0 is the diagonal the diamond's two faces share: its points have the same position in either face's frame, and every caller of _decode uses the position (xyz, neighbours), never the frame"
_POLE_TILE = "tile 11 is TILE_S, a pole: np.where takes the pole branch for it, so the second branch never sees tile 11"
_POLE_OR = "tile == TILE_N implies pole, so pole | (tile == TILE_N) is pole: the south pole is marked VERTEX_N here and VERTEX_S by the next line, as before"
_KINDS = "numpy dtype kinds are single letters from 'biufcmMOSUV': adding X to the set of accepted kinds accepts nothing more"
_SAME_ORIGIN = "with no movable job both branches plan the new hexagon from where the queue ends: future_pose is the end of the chain from here() (won, mapped, restore), and start() re-plans the head from the same here(), since the agent moves the robot only between a start and its mapped, or before a restore (agents/robot/agent.py), which re-chain from here()"
_SAME_ROUTE = "i = len(movable) + 1 slices the queue as i = len(movable) does: the same route again, which cannot beat itself by 1e-9"
_TOLERANCE = "totals are sums of float path lengths: one landing exactly 1e-9 below the best so far, the only case where < and <= differ, is not a case the rule is about (the tolerance exists so that float noise never reorders a tie)"
_NEVER_EMPTY = "every caller of _quote passes at least the new hexagon's own plan in `jobs`, so the else branch never runs"
_FALSY_END = "_pinned_end is read only as `self._pinned_end or self.here()` while a job is pinned, and start() sets it before pinning: '' and None are both falsy and never read"
_LEG_MEMO = "PathMemo only saves planning a leg twice within one quote: each leg is the same shortest path either way (test_shared_plans_price_exactly_as_planning_every_route_afresh compares the results); the plans themselves are counted by test_a_quote_plans_each_hexagon_from_each_pose_once"
_ZERO_MINIMUM = "a score is in [0, 1] (a Beta mean; Order refuses a minimum outside 0..1), so with a minimum of 0 the next test, score >= 0, returns [] as well"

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
    "sim.grid.grid.xǁGoldbergGridǁ_as_ids__mutmut_4": (
        'if arr.dtype.kind not in "XXuiXX":',
        _KINDS,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_61": (
        "corner[(e0 == 1) & (e2 == 0)] = 0",
        _T1_CORNER + "; and " + _CORNER_0,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_63": (
        "corner[(e0 == 0) & (e2 == 1)] = 0",
        _T1_CORNER + "; and " + _CORNER_0,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_80": (
        "at_vertex = corner > 0",
        _CORNER_0,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_canonical__mutmut_81": (
        "at_vertex = corner >= 1",
        _CORNER_0,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_12": (
        "d = np.clip(tile - 1, None, 9)",
        _POLE_D,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_13": (
        "d = np.clip(tile - 1, 0, None)",
        _POLE_D,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_20": (
        "d = np.clip(tile - 1, 0, 10)",
        _POLE_D,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_22": (
        "second = x <= 0",
        _DIAGONAL,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_23": (
        "second = x < 1",
        _DIAGONAL + " (and x is an integer)",
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_51": (
        "vertex = np.full(face.shape, -2, dtype=np.int64)",
        _SENTINEL.replace("corner", "vertex"),
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_decode__mutmut_53": (
        "vertex[pole | (tile == TILE_N)] = VERTEX_N",
        _POLE_OR,
    ),
    "sim.grid.grid.xǁGoldbergGridǁ_fields__mutmut_45": (
        "(tile >= 1) & (tile <= 11) & (s >= 0) & (s < T) & (y >= 0) & (y < T),",
        _POLE_TILE,
    ),
    "agents.pricing.xǁJobPricerǁ_best_quote__mutmut_1": (
        "if not self.insertion and len(self.queue) == self.pinned:",
        _SAME_ORIGIN,
    ),
    "agents.pricing.xǁJobPricerǁ_best_quote__mutmut_27": (
        "for i in range(len(movable) + 2):",
        _SAME_ROUTE,
    ),
    "agents.pricing.xǁJobPricerǁ_best_quote__mutmut_38": (
        "if best is None or total <= best[0] - 1e-9:",
        _TOLERANCE,
    ),
    "agents.pricing.xǁJobPricerǁ_quote__mutmut_22": (
        "end_pose=jobs[-1].end_pose if (jobs) or True else self.future_pose,",
        _NEVER_EMPTY,
    ),
    "agents.pricing.xǁJobPricerǁmapped__mutmut_16": (
        'self._pinned_end = ""',
        _FALSY_END,
    ),
    "agents.pricing.xǁJobPricerǁplan_from__mutmut_6": (
        "self.world, pose, hexagon_id, self.mode, robot=self.robot_name, paths=None",
        _LEG_MEMO,
    ),
    "agents.pricing.xǁJobPricerǁplan_from__mutmut_12": (
        "self.world, pose, hexagon_id, self.mode, robot=self.robot_name, )",
        _LEG_MEMO,
    ),
    "agents.make_or_buy.x_seller_shortfalls__mutmut_2": (
        "if minimum < 0:",
        _ZERO_MINIMUM,
    ),
}
