"""Worlds and tasks: batched pymunk physics, perception, motor schemas and task rules.

Every array carries a leading batch axis B (worlds stepped in lockstep) and a robot axis N.
"""
