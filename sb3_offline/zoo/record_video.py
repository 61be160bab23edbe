"""``python -m sb3_offline.zoo.record_video``: RL Zoo's own ``record_video`` for sb3-offline's algorithms (every RL Zoo
flag: ``--algo``, ``--env``, ``-f LOG_FOLDER``, ``--exp-id``, ``-n``, ``--load-best``, ``-o OUTPUT_FOLDER``...).

RL Zoo's ``record_video`` has no ``main()``: it runs as a module, so it is run here as a module after :func:`register`.
"""

from __future__ import annotations

import runpy
import sys

from sb3_offline.zoo import register


def main(argv: list[str] | None = None) -> None:
    register()
    saved = sys.argv
    sys.argv = ["rl_zoo3.record_video", *(sys.argv[1:] if argv is None else argv)]
    try:
        runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=True)
    finally:
        sys.argv = saved


if __name__ == "__main__":
    main()
