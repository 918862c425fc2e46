"""The run-time controller (controller: ServoController), its learned state, learning from a
recorded log, the loop over a plant, the engines' Python entry points.
"""
