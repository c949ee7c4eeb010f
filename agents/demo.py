"""The main job, `make demo`.

Until the end-to-end market demo lands (agents issue), this runs the parts that are real:
it compiles every contract and reports what the build produced.
"""

from __future__ import annotations

import sys

from contracts import build


def main() -> int:
    try:
        built = build.build_all()
    except build.BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"compiled {len(built)} contract(s) for AVM {build.TARGET_AVM_VERSION}:")
    for contract in built:
        print(f"  {contract.app_name}: {contract.arc56.relative_to(build.PROJECT_ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
