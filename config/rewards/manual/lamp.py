"""lamp by hand: reach the bulb, carry it over the socket, lower it in, press it down (its turn), reach the
hood, carry it over the lamp, lower it onto its seat."""

SCREWED_IN_RAD = 6.283185307179586


def reward(state):
    grip, bulb, hood = state.pos("gripper"), state.pos("bulb"), state.pos("hood")
    if state.flag("on.hood.lamp"):
        return 8.0, 7
    if state.flag("aligned.hood"):
        return 6.0 + math.exp(-float(np.linalg.norm(hood - state.pos("hood_seat")))), 6
    if state.flag("grasped.hood"):
        return 5.0 + math.exp(-float(np.linalg.norm(hood - state.pos("hood_above_lamp")))), 5
    if state.flag("screwed.bulb"):
        return 4.0 + math.exp(-float(np.linalg.norm(grip - hood))), 4
    if state.flag("engaged.bulb"):
        return 3.0 + min(max(state["bulb.screw_rad"] / SCREWED_IN_RAD, 0.0), 1.0), 3
    if state.flag("aligned.bulb"):
        return 2.0 + math.exp(-float(np.linalg.norm(bulb - state.pos("bulb_in_socket")))), 2
    if state.flag("grasped.bulb"):
        return 1.0 + math.exp(-float(np.linalg.norm(bulb - state.pos("bulb_above_socket")))), 1
    return math.exp(-float(np.linalg.norm(grip - bulb))), 0
