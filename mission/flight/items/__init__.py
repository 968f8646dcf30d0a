"""Plan -> MISSION_ITEM_INT lists (mission, fence, rally), and the fence the vehicle holds."""
