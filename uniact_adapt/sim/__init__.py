"""PyBullet simulation of a robot workspace: scenes, tasks and scripted experts."""
