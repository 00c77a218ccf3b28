"""put_item_in_drawer by hand: reach the handle, pull (the drawer's travel), reach the block, carry it over the
drawer."""

DRAWER_OPEN_M = 0.16


def reward(state):
    grip, block = state.pos("gripper"), state.pos("block")
    if state.flag("in.block.middle_drawer"):
        return 5.0 + state["gripper.open"], 4
    if state.flag("grasped.block"):
        return 3.0 + math.exp(-float(np.linalg.norm(block - state.pos("middle_drawer")))), 3
    if state.flag("open.middle_drawer"):
        return 2.0 + math.exp(-float(np.linalg.norm(grip - block))), 2
    if state.flag("grasped.middle_drawer_handle"):
        return 1.0 + min(max(state["middle_drawer.q"] / DRAWER_OPEN_M, 0.0), 1.0), 1
    return math.exp(-float(np.linalg.norm(grip - state.pos("middle_drawer_handle")))), 0
