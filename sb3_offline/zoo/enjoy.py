"""``python -m sb3_offline.zoo.enjoy``: RL Zoo's own ``enjoy`` for sb3-offline's algorithms (every RL Zoo flag:
``-f LOG_FOLDER``, ``--load-best``, ``--exp-id``, ``--no-render``, ``-n``...)."""

from __future__ import annotations

import sys

from sb3_offline.zoo import register


def main(argv: list[str] | None = None) -> None:
    register()
    from rl_zoo3.enjoy import enjoy  # RL Zoo is the [zoo] extra

    saved = sys.argv
    sys.argv = [saved[0], *(sys.argv[1:] if argv is None else argv)]
    try:
        enjoy()
    finally:
        sys.argv = saved


if __name__ == "__main__":
    main()
