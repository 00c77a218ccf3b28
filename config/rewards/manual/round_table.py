"""round_table by hand: reach the leg, carry it over the base's collar, lower it in, press it down (its turn),
reach the tabletop, carry it over the leg, lower it on, press it down (its turn)."""

SCREWED_IN_RAD = 6.283185307179586


def reward(state):
    grip, leg, top = state.pos("gripper"), state.pos("leg"), state.pos("tabletop")
    if state.flag("screwed.tabletop"):
        return 9.0, 8
    if state.flag("engaged.tabletop"):
        return 7.0 + min(max(state["tabletop.screw_rad"] / SCREWED_IN_RAD, 0.0), 1.0), 7
    if state.flag("aligned.tabletop"):
        return 6.0 + math.exp(-float(np.linalg.norm(top - state.pos("tabletop_on_leg")))), 6
    if state.flag("grasped.tabletop"):
        return 5.0 + math.exp(-float(np.linalg.norm(top - state.pos("tabletop_above_leg")))), 5
    if state.flag("screwed.leg"):
        return 4.0 + math.exp(-float(np.linalg.norm(grip - top))), 4
    if state.flag("engaged.leg"):
        return 3.0 + min(max(state["leg.screw_rad"] / SCREWED_IN_RAD, 0.0), 1.0), 3
    if state.flag("aligned.leg"):
        return 2.0 + math.exp(-float(np.linalg.norm(leg - state.pos("leg_in_base")))), 2
    if state.flag("grasped.leg"):
        return 1.0 + math.exp(-float(np.linalg.norm(leg - state.pos("leg_above_base")))), 1
    return math.exp(-float(np.linalg.norm(grip - leg))), 0
