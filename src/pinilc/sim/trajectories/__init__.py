"""The desired motions: the paper's q_d and the motions of any robot (motion), the engines' table
on the integration grid (grid), exciting motions (excitation).
"""
