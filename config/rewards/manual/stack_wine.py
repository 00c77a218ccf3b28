"""stack_wine by hand: reach the bottle's neck, carry the bottle to the rack's slot."""


def reward(state):
    to_slot = float(np.linalg.norm(state.pos("bottle") - state.pos("rack_slot")))
    if state.flag("on.bottle.rack"):
        return 3.0 + math.exp(-to_slot), 2
    if state.flag("grasped.bottle"):
        return 1.0 + math.exp(-to_slot), 1
    return math.exp(-float(np.linalg.norm(state.pos("gripper") - state.pos("bottle_neck")))), 0
