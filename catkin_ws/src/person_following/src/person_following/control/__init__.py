"""Velocity commands: the paper's regions, the proportional follower, the search, the
safety check every command passes, the distance filter and the operator arbitration.

Import from the module that defines a name: ``person_following.control.regions`` and so on.
"""
