"""empty_container by hand: item by item, reach it (level 2i) and carry it over the small container (2i + 1);
one more level when all three are in."""


def reward(state):
    grip, target = state.pos("gripper"), state.pos("small_container")
    if all(state.flag("in." + item + ".small_container") for item in ("item1", "item2", "item3")):
        return 7.0, 6
    # the first item of the three that is not in yet is the one in progress (plan order)
    for i in range(3):
        item = ("item1", "item2", "item3")[i]
        if not state.flag("in." + item + ".small_container"):
            if state.flag("grasped." + item):
                return 2.0 * i + 1.0 + math.exp(-float(np.linalg.norm(state.pos(item) - target))), 2 * i + 1
            return 2.0 * i + math.exp(-float(np.linalg.norm(grip - state.pos(item)))), 2 * i
    return 0.0, 0
