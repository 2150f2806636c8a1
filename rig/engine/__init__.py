"""The engine: runs a plan's units on the instruments (see README, "The engine").

It reads the plan through the vocabulary (`rig.vocabulary`) and each step's commands
through the step kinds' registry (`rig.steps`); it imports no protocol parsing.
"""
