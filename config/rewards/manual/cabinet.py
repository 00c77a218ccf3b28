"""cabinet by hand: for each door reach it, carry its hinge tube over its pole, slide it down the pole; then
reach the top, carry it over the body, lower it on, press it down (half a turn, then the other half)."""

HALF_TURN_RAD = 3.141592653589793


def reward(state):
    grip, door1, door2, top = state.pos("gripper"), state.pos("door1"), state.pos("door2"), state.pos("top")
    turned = state["top.screw_rad"] / HALF_TURN_RAD
    if state.flag("screwed.top"):
        return 12.0, 11
    if state.flag("half_screwed.top"):
        return 10.0 + min(max(turned - 1.0, 0.0), 1.0), 10
    if state.flag("engaged.top"):
        return 9.0 + min(max(turned, 0.0), 1.0), 9
    if state.flag("aligned.top"):
        return 8.0 + math.exp(-float(np.linalg.norm(top - state.pos("top_on_body")))), 8
    if state.flag("grasped.top"):
        return 7.0 + math.exp(-float(np.linalg.norm(top - state.pos("top_above_body")))), 7
    if state.flag("inserted.door2"):
        return 6.0 + math.exp(-float(np.linalg.norm(grip - top))), 6
    if state.flag("aligned.door2"):
        return 5.0 + math.exp(-float(np.linalg.norm(state.pos("door2_hinge") - state.pos("pole2_foot")))), 5
    if state.flag("grasped.door2"):
        return 4.0 + math.exp(-float(np.linalg.norm(state.pos("door2_hinge") - state.pos("pole2_top")))), 4
    if state.flag("inserted.door1"):
        return 3.0 + math.exp(-float(np.linalg.norm(grip - door2))), 3
    if state.flag("aligned.door1"):
        return 2.0 + math.exp(-float(np.linalg.norm(state.pos("door1_hinge") - state.pos("pole1_foot")))), 2
    if state.flag("grasped.door1"):
        return 1.0 + math.exp(-float(np.linalg.norm(state.pos("door1_hinge") - state.pos("pole1_top")))), 1
    return math.exp(-float(np.linalg.norm(grip - door1))), 0
