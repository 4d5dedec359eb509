# SPDX-License-Identifier: GPL-3.0-or-later
"""One TUM fr1_rpy contender timed alone in a fresh process, for ``bench registration``.

``python3 -m benchmarks.tum_alone {verdant,consecutive,open3d} REPEAT`` prints
``{"samples_ms": [...]}``: the same inputs and timing as the bench's own TUM rows (one untimed
warm-up, then REPEAT runs), without whatever the bench process ran before. Open3D's odometry is
sensitive to that: its per-frame buffers are large enough for glibc to map and unmap them each
frame until earlier frees in the process have raised glibc's thresholds.
"""

from __future__ import annotations

import json
import sys

from benchmarks.driver import time_python
from benchmarks.registration import _open3d, tum_contenders, tum_inputs


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("verdant", "consecutive", "open3d") or not argv[1].isdigit():
        print("usage: python3 -m benchmarks.tum_alone {verdant,consecutive,open3d} REPEAT",
              file=sys.stderr)
        return 2
    sequence, clouds, names, _ = tum_inputs()
    runs = tum_contenders(_open3d(), sequence, clouds, names)
    print(json.dumps({"samples_ms": time_python(runs[argv[0]], max(1, int(argv[1])))}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
