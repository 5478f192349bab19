"""The mission core (pure): the rules both ways to fly obey, written once.

``legs`` (Leg, make_leg, the minimum leg), ``schedule`` (the decision schedule), ``streams`` (the
random stream per robot), ``fence`` (the waypoint fence and its margin), ``observations`` (the
observation set), ``peers`` (the peer table with expiry), ``messages`` (PeerUpdate), ``decision``
(the planner's inputs). The fast simulator (``sim/``) and the agent (``agent/``) import it; it
imports neither of them, nor the scenario's ground truth (``swarm_mission/world/``: the field, the
detector's and the sensor's truth, the starts), which builds on it (tests/test_architecture.py).
"""
