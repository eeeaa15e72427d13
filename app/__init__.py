"""The command line, scenarios, the loop, recording, evaluation: one subpackage per subsystem.

app.run, app.force and app.planner each register their own CLI verbs (`commands.register`); app.fragile
gives `bench` its fragile target. errors, machine, pool and verbs are shared by all of them.
"""
