"""Studies, planning, seeding, the Ray executor, sinks, resume and the command line."""
