"""Diversity, difference, statistics and convergence (thesis chapter 5, Appendix B).

Works on numpy arrays and tables only; imports neither `sim` nor `learners`.
"""
