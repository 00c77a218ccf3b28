"""take_shoes_out_of_box by hand: open the lid (half reaching its handle, half its angle), then for each shoe
reach it and carry it to its spot on the table."""

LID_OPEN_RAD = 1.57


def dist(a, b):
    return float(np.linalg.norm(a - b))


def reward(state):
    grip = state.pos("gripper")
    if state.flag("on.shoe1.table") and state.flag("on.shoe2.table"):
        return 6.0 + math.exp(-dist(state.pos("shoe2"), state.pos("shoe2_spot"))), 5
    if state.flag("on.shoe2.table"):
        return 5.0, 5
    if state.flag("grasped.shoe2"):
        return 4.0 + math.exp(-dist(state.pos("shoe2"), state.pos("shoe2_spot"))), 4
    if state.flag("on.shoe1.table"):
        return 3.0 + math.exp(-dist(grip, state.pos("shoe2"))), 3
    if state.flag("grasped.shoe1"):
        return 2.0 + math.exp(-dist(state.pos("shoe1"), state.pos("shoe1_spot"))), 2
    if state.flag("open.box"):
        return 1.0 + math.exp(-dist(grip, state.pos("shoe1"))), 1
    lid = min(max(state["lid.q"] / LID_OPEN_RAD, 0.0), 1.0)
    return 0.5 * math.exp(-dist(grip, state.pos("lid_handle"))) + 0.5 * lid, 0
