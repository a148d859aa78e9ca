"""What picks a behaviour: hand-coded strategies (FSAs), Q-learning and reward functions."""
