"""put_shoes_in_box by hand: open the lid, then for each shoe reach it and carry it over the box."""

LID_OPEN_RAD = 1.57


def reward(state):
    grip, box = state.pos("gripper"), state.pos("box")
    shoe1, shoe2 = state.pos("shoe1"), state.pos("shoe2")
    if state.flag("in.shoe1.box") and state.flag("in.shoe2.box"):
        return 7.0, 5
    if state.flag("in.shoe2.box"):
        return 5.0, 5
    if state.flag("grasped.shoe2"):
        return 4.0 + math.exp(-float(np.linalg.norm(shoe2 - box))), 4
    if state.flag("in.shoe1.box"):
        return 3.0 + math.exp(-float(np.linalg.norm(grip - shoe2))), 3
    if state.flag("grasped.shoe1"):
        return 2.0 + math.exp(-float(np.linalg.norm(shoe1 - box))), 2
    if state.flag("open.box"):
        return 1.0 + math.exp(-float(np.linalg.norm(grip - shoe1))), 1
    opening = min(max(state["lid.q"] / LID_OPEN_RAD, 0.0), 1.0)
    return 0.5 * (math.exp(-float(np.linalg.norm(grip - state.pos("lid_handle")))) + opening), 0
