"""Datasets: LeRobot v3 recording, relabelling and feature mapping."""
