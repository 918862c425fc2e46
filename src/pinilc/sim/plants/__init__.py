"""The plants: the scenario's plant and nominal model (build), the base of other simulators' plants
(external), MuJoCo and Drake plants, URDF text for their importers.
"""
