"""Print grid2op's unitary set_bus topology counts per substation (`get_all_unitary_topologies_set`,
`_count_only=True`) for a dataset, with add_alone_line True (grid2op's default) and False.
tests/env_actions_track1.rs holds gridsentry's enumeration to these figures.

    .venv/bin/python tools/reference/count_unitary_topologies.py data/l2rpn_neurips_2020_track1
"""

import json
import sys
import warnings

import grid2op
from lightsim2grid import LightSimBackend


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "data/l2rpn_neurips_2020_track1"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(path, backend=LightSimBackend())
    space = env.action_space
    cls = type(space)
    out = {"dataset": path, "grid2op": grid2op.__version__, "sub_info": [int(x) for x in cls.sub_info]}
    for alone in (True, False):
        per = [
            int(cls.get_all_unitary_topologies_set(space, s, add_alone_line=alone, _count_only=True)[0])
            for s in range(cls.n_sub)
        ]
        out[f"add_alone_line_{alone}".lower()] = {"total": sum(per), "per_substation": per}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
