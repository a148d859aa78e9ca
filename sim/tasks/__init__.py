"""Task modules (one per task of the thesis: foraging, soccer, movement)."""
