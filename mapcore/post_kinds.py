"""The kinds of post a centrally planned policy gives a robot (PassDown.kinds): here, so that a robot can
tell them apart without importing the planner (mapcore/relay_tree.py, which needs SciPy)."""

VIEW = "view"  # a place to see from: the tree's leaf, or an excursion beyond the chain's reach
RELAY = "relay_post"  # a place to stand on a view's chain, to relay
HOLD = "hold"  # no post this iteration: stand where it is
