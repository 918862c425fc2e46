"""What a run gives: Trial and Experiment (experiment), what loading a result checks (load), what
makes a saved result stand alone (files).
"""
